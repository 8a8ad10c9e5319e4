"""Image and array files: `.npy` arrays and PNG/JPEG/TIFF images, read with a one-line error and written
atomically."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sempnbv_cli.errors import InputError

#: Image suffixes read with OpenCV (colour images come back RGB).
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")


def read_array(path: str | Path) -> np.ndarray:
    """A `.npy` array, or an image as (H,W) / (H,W,3) RGB of its own dtype; InputError naming the file."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: file not found")
    suffix = p.suffix.lower()
    if suffix == ".npy":
        try:
            return np.load(p, allow_pickle=False)
        except (ValueError, OSError) as e:
            raise InputError(f"{p}: not a readable .npy array ({e})") from None
    if suffix not in IMAGE_SUFFIXES:
        raise InputError(f"{p}: expected a .npy array or an image ({', '.join(IMAGE_SUFFIXES)})")
    import cv2

    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"{p}: not a readable image")
    if img.ndim == 3:
        img = cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2RGB)
    return img


def write_image_png(path: str | Path, image: np.ndarray) -> Path:
    """An (H,W) uint8/uint16 or (H,W,3) RGB uint8 image as PNG, atomically."""
    import cv2

    from sempnbv_cli.io.atomic import write_bytes

    img = np.asarray(image)
    if img.dtype == bool:
        img = img.astype(np.uint8) * 255
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise InputError(f"{path}: cannot encode as PNG")
    return write_bytes(path, buf.tobytes())


def write_npy(path: str | Path, array: np.ndarray) -> Path:
    """An array as `.npy`, atomically."""
    from sempnbv_cli.io.atomic import atomic_path

    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.save(f, np.asarray(array))
    return Path(path)
