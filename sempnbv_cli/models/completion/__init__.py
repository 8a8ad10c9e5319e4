"""Point-cloud completion: AdaPoinTr re-implemented in plain PyTorch (CPU-friendly, no compiled extensions).

``build_completion_model("tiny")`` gives the 1.78 M-parameter CPU model, ``"paper"`` the 32.5 M-parameter
PCN AdaPoinTr whose state dict matches the official checkpoint (:func:`load_official_checkpoint`).
"""

from sempnbv_cli.models.completion.config import COMPLETION_CONFIGS, AdaPoinTrConfig
from sempnbv_cli.models.completion.model import (
    AdaPoinTr,
    CompletionOutput,
    build_completion_model,
    load_official_checkpoint,
)

__all__ = ["COMPLETION_CONFIGS", "AdaPoinTr", "AdaPoinTrConfig", "CompletionOutput", "build_completion_model",
           "load_official_checkpoint"]
