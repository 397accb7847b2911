#!/usr/bin/env python3
"""Which texel placement Mitsuba 3's `envmap` uses: evaluate the emitter for random directions
and compare with a bilinear lookup of the same file under two placements,

  schema (inlay, Blender):  row y at theta = pi (y + 0.5) / H
  y / (H - 1):              row y at theta = pi y / (H - 1)

(columns at (x + 0.5) / W in both). Prints the mean relative difference of each; the one
Mitsuba uses gives 0. Needs the peers' venv (mitsuba, numpy, OpenEXR).

    python benches/mitsuba_envmap_lookup.py ../shared/bench/scenes/assets/env_sun.hdr
"""
import os
import sys

import mitsuba as mi
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mitsuba_texel_placement import read_map  # noqa: E402


def bilinear(img, fy, fx):
    """Bilinear lookup at continuous texel coordinates, rows clamped, columns wrapped."""
    h, w, _ = img.shape
    y0, x0 = int(np.floor(fy)), int(np.floor(fx))
    ty, tx = fy - y0, fx - x0

    def px(y, x):
        return img[min(max(y, 0), h - 1), x % w]

    top = px(y0, x0) * (1 - tx) + px(y0, x0 + 1) * tx
    bottom = px(y0 + 1, x0) * (1 - tx) + px(y0 + 1, x0 + 1) * tx
    return top * (1 - ty) + bottom * ty


def main():
    mi.set_variant("scalar_rgb")
    for path in sys.argv[1:]:
        src = read_map(path).astype(np.float64)
        h, w, _ = src.shape
        emitter = mi.load_dict({"type": "envmap", "filename": os.path.abspath(path)})
        rng = np.random.default_rng(1)
        err = np.zeros(2)
        n = 3000
        for _ in range(n):
            # Mitsuba's envmap frame: +Y is the zenith, u = atan2(x, -z) / 2 pi.
            s, q = rng.random(), rng.uniform(0.02, 0.98)
            theta, phi = q * np.pi, s * 2 * np.pi
            d = mi.Vector3f(np.sin(phi) * np.sin(theta), np.cos(theta), -np.cos(phi) * np.sin(theta))
            si = mi.SurfaceInteraction3f()
            si.wi = -d
            value = np.array(emitter.eval(si))
            norm = np.abs(value).sum() + 1e-6
            for k, fy in enumerate((q * h - 0.5, q * (h - 1))):
                err[k] += np.abs(value - bilinear(src, fy, s * w - 0.5)).sum() / norm
        print(f"{path} ({w}x{h}): mean relative difference, schema placement {err[0] / n:.4f}, "
              f"y/(H-1) placement {err[1] / n:.4f}")


if __name__ == "__main__":
    main()
