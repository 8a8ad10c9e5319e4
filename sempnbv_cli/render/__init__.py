"""Renderers: organ-coloured previews (`preview`) and the sensor renderer backends (raycast; pyrender later)
producing RenderedFrame."""

from sempnbv_cli.render.backends import DEFAULT_BACKEND, RENDER_BACKENDS, Renderer, make_renderer
from sempnbv_cli.render.frame import RenderedFrame
from sempnbv_cli.render.raycast import RaycastRenderer, RayHits
from sempnbv_cli.render.rays import pinhole_rays
from sempnbv_cli.render.shading import ShadingParams

__all__ = [
    "DEFAULT_BACKEND", "RENDER_BACKENDS", "RaycastRenderer", "RayHits", "RenderedFrame", "Renderer",
    "ShadingParams", "make_renderer", "pinhole_rays",
]
