#!/usr/bin/env python3
"""Resample a bench scene's lat-long map so that inlay, reading it with the schema's texel
placement (row y at theta = pi (y + 0.5) / H), sees what Mitsuba 3 reads from the original
(row y at theta = pi y / (H - 1); columns at (x + 0.5) / W), both bilinear. Writes the map
and a copy of the scene that uses it, to show how much of a render's difference from a
Mitsuba reference is this placement (BENCHMARKS.md, "Fireflies at 256 spp (EPYC, 2026-12-17)").

    python benches/mitsuba_texel_placement.py ../shared/bench/scenes/sphere_sun.json OUT_DIR
    inlay render OUT_DIR/sphere_sun.json --spp 256 --out x.exr

The resampled map is inlay's bilinear lookup of Mitsuba's bilinear field, so it is exact
only where the map is smooth at the scale of an output texel: fine for `env_sun.hdr` at the
default 8x (the sky above the plane then matches the reference to 1e-5), not for maps with
texel-sharp lights such as `studio_small_03_1k.hdr`. `mitsuba_envmap_lookup.py` checks the
placement itself. Needs numpy and OpenEXR (the peers' venv has both).
"""
import argparse
import json
import os
import re

import numpy as np
import OpenEXR


def read_rgbe(path):
    """Radiance .hdr (flat or new-style RLE scanlines, -Y H +X W) as float32 H x W x 3."""
    data = open(path, "rb").read()
    pos = 0
    while True:
        end = data.index(b"\n", pos)
        line, pos = data[pos:end], end + 1
        if not line.strip():
            break
    end = data.index(b"\n", pos)
    m = re.match(rb"-Y (\d+) \+X (\d+)", data[pos:end])
    if not m:
        raise SystemExit(f"{path}: only -Y H +X W images are supported")
    pos = end + 1
    h, w = int(m.group(1)), int(m.group(2))
    px = np.zeros((h, w, 4), np.uint8)
    for y in range(h):
        if data[pos] == 2 and data[pos + 1] == 2 and 8 <= w < 32768:
            pos += 4
            for c in range(4):
                x = 0
                while x < w:
                    n = data[pos]
                    pos += 1
                    if n > 128:
                        n -= 128
                        px[y, x:x + n, c] = data[pos]
                        pos += 1
                    else:
                        px[y, x:x + n, c] = np.frombuffer(data[pos:pos + n], np.uint8)
                        pos += n
                    x += n
        else:
            px[y] = np.frombuffer(data[pos:pos + 4 * w], np.uint8).reshape(w, 4)
            pos += 4 * w
    e = px[..., 3].astype(np.int32)
    scale = np.where(e > 0, np.ldexp(1.0, e - 136), 0.0)
    return (px[..., :3] * scale[..., None]).astype(np.float32)


def read_map(path):
    if path.lower().endswith(".hdr"):
        return read_rgbe(path)
    with OpenEXR.File(path) as f:
        ch = f.channels()
        if "RGB" in ch:
            return np.asarray(ch["RGB"].pixels, np.float32)
        return np.stack([np.asarray(ch[c].pixels, np.float32) for c in "RGB"], -1)


def resample(src, fy, out_w):
    """src at fractional texel rows fy (clamped at the poles) and at the schema's column centres
    of an out_w-wide map, bilinear, columns wrapped."""
    h, w, _ = src.shape
    y0 = np.floor(fy).astype(int)
    ty = (fy - y0)[:, None, None]
    y1 = np.clip(y0 + 1, 0, h - 1)
    y0 = np.clip(y0, 0, h - 1)
    fx = (np.arange(out_w) + 0.5) / out_w * w - 0.5
    x0 = np.floor(fx).astype(int)
    tx = (fx - x0)[None, :, None]
    x0 %= w
    x1 = (x0 + 1) % w
    top = src[y0][:, x0] * (1 - tx) + src[y0][:, x1] * tx
    bottom = src[y1][:, x0] * (1 - tx) + src[y1][:, x1] * tx
    return np.ascontiguousarray(top * (1 - ty) + bottom * ty, dtype=np.float32)


def mitsuba_placed(src, out_h, out_w):
    """src looked up as Mitsuba does, sampled at the schema's texel centres of out_h x out_w."""
    return resample(src, (np.arange(out_h) + 0.5) / out_h * (src.shape[0] - 1), out_w)


def schema_placed(src, out_h, out_w):
    """The inverse: a map that Mitsuba, reading it with its placement, sees as inlay sees src
    (row y of the output at theta = pi y / (out_h - 1))."""
    return resample(src, np.arange(out_h) / (out_h - 1) * src.shape[0] - 0.5, out_w)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("out_dir")
    ap.add_argument("--scale", type=int, default=8, help="output map size / input size (default 8)")
    ap.add_argument("--for-mitsuba", action="store_true",
                    help="the inverse: a map for Mitsuba that it reads as the schema reads the original")
    a = ap.parse_args()
    scene_dir = os.path.dirname(os.path.abspath(a.scene))
    scene = json.load(open(a.scene))
    env_path = os.path.join(scene_dir, scene["environment"]["path"])
    src = read_map(env_path)
    if a.for_mitsuba:
        out = schema_placed(src, src.shape[0] * a.scale + 1, src.shape[1] * a.scale)
    else:
        out = mitsuba_placed(src, src.shape[0] * a.scale, src.shape[1] * a.scale)
    os.makedirs(a.out_dir, exist_ok=True)
    name = os.path.splitext(os.path.basename(a.scene))[0]
    suffix = "_schema_placed_for_mitsuba" if a.for_mitsuba else "_mitsuba_placed"
    map_out = os.path.abspath(os.path.join(a.out_dir, name + suffix + ".exr"))
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    OpenEXR.File(header, {"RGB": out}).write(map_out)
    # Paths in the copy are absolute, so it can live anywhere.
    for key in ("camera",):
        if isinstance(scene.get(key), str):
            scene[key] = os.path.join(scene_dir, scene[key])
    for obj in scene.get("objects", []):
        if isinstance(obj.get("path"), str):
            obj["path"] = os.path.join(scene_dir, obj["path"])
    scene["environment"]["path"] = map_out
    scene_out = os.path.join(a.out_dir, name + ("_for_mitsuba" if a.for_mitsuba else "") + ".json")
    json.dump(scene, open(scene_out, "w"), indent=1)
    print(f"map {src.shape[1]}x{src.shape[0]} -> {out.shape[1]}x{out.shape[0]}, mean "
          f"{src.reshape(-1, 3).mean(0, dtype=np.float64).round(4)} -> {out.reshape(-1, 3).mean(0, dtype=np.float64).round(4)}; wrote {scene_out}")


if __name__ == "__main__":
    main()
