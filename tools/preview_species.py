"""Developer aid: render top/side previews of a species module's test model and variants.

Usage: .venv/bin/python tools/preview_species.py MODULE [OUT.png] [N_VARIANTS]
e.g.   .venv/bin/python tools/preview_species.py boxwood /tmp/boxwood.png 4
"""

import importlib
import sys
import time
import zlib

import cv2
import numpy as np

from sempnbv_cli.plants.pot import PotGeometry, pot_mesh
from sempnbv_cli.render.preview import plant_views

name = sys.argv[1]
out = sys.argv[2] if len(sys.argv) > 2 else f"{name}.png"
n_var = int(sys.argv[3]) if len(sys.argv) > 3 else 3
mod = importlib.import_module(f"sempnbv_cli.plants.species.{name}")
tiles = []
for variant in range(n_var):
    rng = np.random.default_rng([0, zlib.crc32(name.encode()), variant])
    t = time.perf_counter()
    mesh = mod.build(rng, test_model=(variant == 0)).build(name, variant)
    dt = time.perf_counter() - t
    h, w = mesh.height_width_m()
    print(f"variant {variant}{' (test)' if variant == 0 else ''}: {dt:.2f} s, {mesh.n_faces} faces, "
          f"H {h * 100:.1f} cm x W {w * 100:.1f} cm, area {mesh.surface_area():.4f} m2, "
          f"labels {mesh.label_face_counts()}")
    top, side = plant_views(mesh, 320, extra=[pot_mesh(PotGeometry())])
    tiles.append(np.concatenate([top, side], axis=1))
cv2.imwrite(out, cv2.cvtColor(np.concatenate(tiles, axis=0), cv2.COLOR_RGB2BGR))
print("wrote", out)
