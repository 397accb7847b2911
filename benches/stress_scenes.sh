#!/usr/bin/env bash
# Scenes that stress what ../shared/bench does not, in the interchange schema that both inlay
# and ../shared/peers/render_mitsuba.py read, written to target/stress/ (maps and meshes made
# by the peers' own generators):
#   stress_lowsun_glossy  800×600, the principal point off centre (520, 190), a sun 8° above
#                         the horizon, a glossy sphere (roughplastic, α 0.08) and a diffuse one;
#   stress_1m_mesh        a 1M-triangle torus (roughplastic) under bunny_sky's studio probe;
#   stress_glass          a glass sphere (η 1.5) beside a diffuse one on the ground under the
#                         studio probe: caustics through glass, which only BSDF sampling finds.
# The peer script has no dielectric: benches/mitsuba_peer.py (which side_by_side.sh runs) adds
# Mitsuba's own to its materials.
# Usage: PEERS_PY=../peers-venv/bin/python bash benches/stress_scenes.sh
#        then SCENES="target/stress/stress_lowsun_glossy.json target/stress/stress_1m_mesh.json
#             target/stress/stress_glass.json" \
#             PEERS_PY=… bash benches/side_by_side.sh 64 2
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PEERS_PY:-../peers-venv/bin/python}
out=target/stress
mkdir -p "$out"
"$PY" ../shared/peers/make_envmap.py --out "$out/lowsun.exr" --width 512 --height 256 --sun-el 8 \
  --sun-az 200 --sun-radius 1.5 --sun-to-sky 4 >/dev/null
"$PY" ../shared/peers/make_mesh.py --out "$out/torus_1m" --nu 1000 --nv 500 >/dev/null
"$PY" - "$out" <<'PY'
import json, os, sys
out = os.path.abspath(sys.argv[1])
probe = os.path.abspath("../shared/data/probes/polyhaven_1k/studio_small_03_1k.hdr")
ground = {"z": 0.0, "size": 100.0, "albedo": [0.5, 0.5, 0.5], "shadow_catcher": True}
def look_at(eye, target, width, height, f, cx, cy):
    """OpenCV camera (x right, y down, z forward) at eye looking at target, +Z up."""
    sub = lambda a, b: [a[i] - b[i] for i in range(3)]
    cross = lambda a, b: [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    unit = lambda a: [c / sum(x * x for x in a) ** 0.5 for c in a]
    z = unit(sub(target, eye))
    x = unit(cross(z, [0.0, 0.0, 1.0]))
    y = cross(z, x)
    r = [x, y, z]
    t = [-sum(r[i][j] * eye[j] for j in range(3)) for i in range(3)]
    return {"width": width, "height": height, "K": [[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]],
            "R": r, "t": t, "dist": [0, 0, 0, 0, 0]}
# 800×600, looking at the spheres from 3.5 m; the principal point off centre (520, 190), so
# the spheres sit low and left of it.
lowsun = {
    "version": 1,
    "camera": look_at([0.6, -3.4, 1.1], [0.35, 0.0, 0.6], 800, 600, 900.0, 520.0, 190.0),
    "environment": {"path": os.path.join(out, "lowsun.exr"), "rotation_deg": 0.0, "intensity": 1.0},
    "ground": ground,
    "objects": [
        {"type": "sphere", "center": [-0.35, 0.0, 0.3], "radius": 0.3,
         "material": {"type": "roughplastic", "albedo": [0.2, 0.35, 0.7], "alpha": 0.08, "ior": 1.5}},
        {"type": "sphere", "center": [0.4, 0.3, 0.25], "radius": 0.25,
         "material": {"type": "diffuse", "albedo": [0.8, 0.6, 0.3]}},
    ],
    "render": {"spp": 64, "max_depth": 8, "seed": 0, "filter": "box"},
}
mesh = {
    "version": 1,
    "camera": {"width": 640, "height": 480, "K": [[760.0, 0.0, 319.5], [0.0, 760.0, 239.5], [0.0, 0.0, 1.0]],
               "R": [[0.896095863357, 0.443860567831, 0.0], [0.134602360007, -0.271744387184, -0.952909855503],
                     [-0.422959109555, 0.853898579668, -0.30325370119]],
               "t": [-0.026799128624, 0.117092023204, 1.280847869502], "dist": [0, 0, 0, 0, 0]},
    "environment": {"path": probe, "rotation_deg": 150.0, "intensity": 0.2},
    "ground": ground,
    "objects": [{"type": "mesh", "path": os.path.join(out, "torus_1m.ply"),
                 "transform": {"translate": [0.0, 0.0, 0.045], "rotate_deg": [0.0, 0.0, 0.0], "scale": 0.3},
                 "material": {"type": "roughplastic", "albedo": [0.75, 0.62, 0.45], "alpha": 0.15, "ior": 1.5}}],
    "render": {"spp": 64, "max_depth": 8, "seed": 0, "filter": "box"},
}
glass = {
    "version": 1,
    "camera": look_at([0.9, -2.2, 1.0], [0.0, 0.0, 0.3], 640, 480, 800.0, 319.5, 239.5),
    "environment": {"path": probe, "rotation_deg": 150.0, "intensity": 0.2},
    "ground": ground,
    "objects": [
        {"type": "sphere", "center": [-0.2, 0.0, 0.3], "radius": 0.3,
         "material": {"type": "dielectric", "ior": 1.5, "tint": [1.0, 1.0, 1.0]}},
        {"type": "sphere", "center": [0.45, 0.35, 0.2], "radius": 0.2,
         "material": {"type": "diffuse", "albedo": [0.7, 0.3, 0.2]}},
    ],
    "render": {"spp": 64, "max_depth": 8, "seed": 0, "filter": "box"},
}
for name, s in [("stress_lowsun_glossy", lowsun), ("stress_1m_mesh", mesh), ("stress_glass", glass)]:
    json.dump(s, open(os.path.join(out, name + ".json"), "w"), indent=1)
    print(os.path.join(out, name + ".json"))
PY
