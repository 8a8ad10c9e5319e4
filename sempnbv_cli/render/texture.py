"""View-independent procedural texture: 3-D value noise evaluated at world positions.

Because the texture is a function of the world point only, a surface point has the same albedo in the left
and the right camera (photo-consistent stereo), while giving matchers texture on otherwise flat leaves.
Lattice values come from a fixed 65,536-entry random table addressed by a multiplicative hash of the
integer lattice coordinates (no visible period within a scene).
"""

from __future__ import annotations

import numpy as np

_TABLE = np.random.default_rng(0x5E4B).random(1 << 16, dtype=np.float32)
_P = np.array([0x8DA6B343, 0xD8163841, 0xCB1AB31F], dtype=np.uint32)[:, None]
#: Default octaves: (feature size m, weight). ≈ 2.5 mm and ≈ 0.7 mm features.
DEFAULT_OCTAVES = ((0.0025, 0.65), (0.0007, 0.35))
#: Points per block: keeps the temporaries cache-resident (≈ 2× faster than whole images).
_BLOCK = 1 << 15


def _value_noise_t(xyz_t: np.ndarray, feature_m: float, salt: np.ndarray | int | None) -> np.ndarray:
    """value_noise on transposed input xyz_t (3,M) float32."""
    q = xyz_t * np.float32(1.0 / feature_m)
    fl = np.floor(q)
    f = q - fl
    w = f * f * (3.0 - 2.0 * f)                         # smoothstep weights (3,M)
    h0 = fl.astype(np.int32).view(np.uint32) * _P       # per-axis hash of lattice corner 0
    h1 = h0 + _P                                        # … of corner 1: (i+1)·P = i·P + P
    if salt is not None:                                # a different pattern per salt value
        h0[2] ^= salt
        h1[2] ^= salt
    xy = (h0[0] ^ h0[1], h1[0] ^ h0[1], h0[0] ^ h1[1], h1[0] ^ h1[1])   # corners (x,y) = 00, 10, 01, 11
    wx, wy, wz = w
    out = None
    for hz in (h0[2], h1[2]):
        c00, c10, c01, c11 = (np.take(_TABLE, ((c ^ hz) >> 16).astype(np.intp)) for c in xy)
        a = c00 + wx * (c10 - c00)
        b = c01 + wx * (c11 - c01)
        plane = a + wy * (b - a)
        out = plane if out is None else out + wz * (plane - out)
    return out


def value_noise(xyz_m: np.ndarray, feature_m: float, salt: np.ndarray | int | None = None) -> np.ndarray:
    """Smooth value noise in [0, 1), (M,) float32, at points xyz_m (M,3) m with lattice spacing feature_m.

    `salt` (an int, or (M,) uint32 per point, e.g. per material) selects an independent pattern."""
    xyz_t = np.ascontiguousarray(np.asarray(xyz_m, dtype=np.float32).T)
    return _value_noise_t(xyz_t, feature_m, None if salt is None else np.asarray(salt, dtype=np.uint32))


def fractal_noise(xyz_m: np.ndarray, octaves: tuple[tuple[float, float], ...] = DEFAULT_OCTAVES,
                  salt: np.ndarray | int | None = None) -> np.ndarray:
    """Weighted sum of value-noise octaves ((feature_m, weight), …), in [0, 1); (M,) float32.

    `salt` as in value_noise (octave k uses salt·(2k+1), so octaves are independent too)."""
    xyz_t = np.ascontiguousarray(np.asarray(xyz_m, dtype=np.float32).T)
    m = xyz_t.shape[1]
    salt = None if salt is None else np.broadcast_to(np.asarray(salt, dtype=np.uint32), (m,))
    total = sum(w for _, w in octaves)
    out = np.zeros(m, dtype=np.float32)
    for s in range(0, m, _BLOCK):
        blk, acc = xyz_t[:, s:s + _BLOCK], out[s:s + _BLOCK]
        for k, (feature_m, weight) in enumerate(octaves):
            o = None if salt is None else salt[s:s + _BLOCK] * np.uint32(2 * k + 1)
            acc += np.float32(weight / total) * _value_noise_t(blk, feature_m, o)
    return out
