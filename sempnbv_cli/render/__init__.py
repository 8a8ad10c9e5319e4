"""Rendering: the sensor renderer backends that turn labelled meshes into RenderedFrame (`raycast`, Open3D
Embree, the default; `pyrender`, optional), the analytic caster of the generic stereo set (`primitives`),
pinhole rays, materials, shading and texture, and organ-coloured previews and contact sheets."""

from sempnbv_cli.render.backends import DEFAULT_BACKEND, RENDER_BACKENDS, Renderer, make_renderer
from sempnbv_cli.render.frame import RenderedFrame
from sempnbv_cli.render.raycast import RaycastRenderer, RayHits
from sempnbv_cli.render.rays import pinhole_rays
from sempnbv_cli.render.shading import ShadingParams

__all__ = [
    "DEFAULT_BACKEND", "RENDER_BACKENDS", "RaycastRenderer", "RayHits", "RenderedFrame", "Renderer",
    "ShadingParams", "make_renderer", "pinhole_rays",
]
