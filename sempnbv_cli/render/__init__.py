"""Renderers: organ-coloured previews now; the sensor renderer backends (raycast, pyrender)."""
