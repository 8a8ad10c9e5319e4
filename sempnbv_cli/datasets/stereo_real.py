"""Real rectified photographs with ground-truth disparity, as a stereo set of the STEREO schema (test split).

The pair is Middlebury 2014 "Motorcycle" (Scharstein et al., GCPR 2014) at a quarter of its resolution, as the
scikit-image wheel ships it (`skimage.data.stereo_motorcycle`: 741 × 500 px, its own calibration), so that it is
available offline. It tells whether a matcher tuned on our renders holds on a real camera's images: real
texture, exposure, noise and optics. It is not a plant: there are no organ labels (semantic 0 everywhere), so
only the "all pixels" rows of Table II apply.

Ground truth: the left view's disparity in px; pixels without ground truth (occlusions, marked inf) are invalid.
The disparity search of SGBM is the dataset's `search_range_px` attribute (Middlebury's ndisp = 280 px at full
resolution, 70 px here, rounded up to a multiple of 16), since fx·B / min_depth would be meant for plants.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np

from sempnbv_cli.errors import InputError
from sempnbv_cli.io.hdf5 import STEREO, H5Writer

FILE_NAME = "stereo_real.h5"
#: Calibration of the quarter-resolution Motorcycle pair (scikit-image's documentation of the data).
MOTORCYCLE_FX_PX = 994.978
MOTORCYCLE_CX_PX, MOTORCYCLE_CY_PX = 311.193, 254.877
MOTORCYCLE_BASELINE_M = 0.193001
#: Middlebury's disparity bound for Motorcycle at full resolution (calib.txt ndisp), px.
MOTORCYCLE_NDISP_FULL_PX = 280
DOWNSAMPLE = 4
TITLE = "real photographs (Middlebury 2014 Motorcycle, quarter resolution)"


def motorcycle_pair() -> dict[str, np.ndarray]:
    """The Motorcycle pair: left/right (H,W,3) uint8, disparity (H,W) float32 px (0 where invalid), valid (H,W)
    bool, semantic (H,W) uint8 (zeros)."""
    try:
        from skimage.data import stereo_motorcycle
    except ImportError as err:
        raise InputError("the real stereo set needs scikit-image (pip install scikit-image)") from err
    left, right, disparity = stereo_motorcycle()
    disparity = np.asarray(disparity, np.float32)
    valid = np.isfinite(disparity) & (disparity > 0)
    disparity = np.where(valid, disparity, 0.0).astype(np.float32)
    return {"left": np.ascontiguousarray(left, np.uint8), "right": np.ascontiguousarray(right, np.uint8),
            "disparity": disparity, "valid": valid, "semantic": np.zeros(disparity.shape, np.uint8)}


def search_range_px() -> int:
    """SGBM's search range for the pair: ndisp at this resolution, rounded up to a multiple of 16."""
    return 16 * math.ceil(MOTORCYCLE_NDISP_FULL_PX / DOWNSAMPLE / 16)


def build_stereo_real(out_dir: str | Path) -> Path:
    """Write out_dir/stereo_real.h5 (test split: the Motorcycle pair) atomically; a finished file is kept."""
    path = Path(out_dir) / FILE_NAME
    if path.is_file():
        return path
    pair = motorcycle_pair()
    sha = hashlib.sha256(b"".join(pair[k].tobytes() for k in ("left", "right", "disparity"))).hexdigest()
    h, w = pair["disparity"].shape
    K = np.array([[MOTORCYCLE_FX_PX, 0.0, MOTORCYCLE_CX_PX], [0.0, MOTORCYCLE_FX_PX, MOTORCYCLE_CY_PX],
                  [0.0, 0.0, 1.0]])
    attrs = {"generator": "stereo-real", "title": TITLE, "baseline_m": MOTORCYCLE_BASELINE_M, "K": K,
             "width_px": w, "height_px": h, "n_pairs": 1, "search_range_px": search_range_px(),
             "semantic_labels": "none: not a plant scene (0 everywhere)",
             "source": "Middlebury 2014 stereo (Scharstein et al., GCPR 2014) via skimage.data.stereo_motorcycle"}
    path.parent.mkdir(parents=True, exist_ok=True)
    with H5Writer(path, STEREO, sha, attrs) as writer:
        rows = {k: pair[k][None] for k in ("left", "right", "disparity", "valid", "semantic")}
        rows["scene"] = np.array([b"middlebury-2014-motorcycle"], dtype="S40")
        rows["T_world_cam"] = np.eye(4)[None]
        writer.append("test", rows)
    return path
