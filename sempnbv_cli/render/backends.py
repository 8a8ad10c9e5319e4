"""Renderer backends behind one small interface, chosen by name.

A backend is a class constructed once per scene as `Backend(meshes, instance_ids, **options)` whose
`render(T_world_cam, intrinsics, *, rgb, normals, rng, baseline_m) -> RenderedFrame` renders a view.
"raycast" (Open3D RaycastingScene) is the default; "pyrender" (optional extra `sempnbv-cli[pyrender]`, headless
OSMesa or EGL) gives PBR-lit RGB with the same depth and labels; it imports OpenGL only when constructed.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from sempnbv_cli.errors import InputError
from sempnbv_cli.geometry.types import LabeledMesh
from sempnbv_cli.render.frame import RenderedFrame
from sempnbv_cli.render.pyrender_backend import PyrenderRenderer
from sempnbv_cli.render.raycast import RaycastRenderer
from sempnbv_cli.sensors.intrinsics import CameraIntrinsics


class Renderer(Protocol):
    name: str

    def render(self, T_world_cam: np.ndarray, intrinsics: CameraIntrinsics, *, rgb: bool = True,
               normals: bool = False, rng: np.random.Generator | None = None,
               baseline_m: float = ...) -> RenderedFrame: ...


#: Backend name → class.
RENDER_BACKENDS: dict[str, type] = {"raycast": RaycastRenderer, "pyrender": PyrenderRenderer}
DEFAULT_BACKEND = "raycast"


def make_renderer(meshes: Sequence[LabeledMesh], instance_ids: Sequence[int],
                  backend: str = DEFAULT_BACKEND, **options) -> Renderer:
    """Build the scene for `backend` from mesh parts and their instance ids (0 = background)."""
    try:
        cls = RENDER_BACKENDS[backend]
    except KeyError:
        raise InputError(f"unknown render backend {backend!r}; available: {sorted(RENDER_BACKENDS)}") from None
    return cls(meshes, instance_ids, **options)
