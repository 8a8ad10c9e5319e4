"""Plain data types (LabeledMesh, LabeledPoints) and point-cloud / mesh operations."""

from sempnbv_cli.geometry.types import (
    BACKGROUND,
    FLOWER,
    LABEL_COLORS,
    LABEL_NAMES,
    LEAF,
    STEM,
    LabeledMesh,
    LabeledPoints,
)

__all__ = [
    "BACKGROUND", "FLOWER", "LABEL_COLORS", "LABEL_NAMES", "LEAF", "STEM",
    "LabeledMesh", "LabeledPoints",
]
