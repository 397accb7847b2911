#!/usr/bin/env bash
# How render time and memory scale (crates/render/benches/scale.rs, one process a case):
# bunny_sky at 0.25, 1 and 4 megapixels, and with a sphere of 10k … 10M triangles in the
# bunny's place; then a 4K insertion's peak memory (insert_bunny at 3840×2160).
# Usage: bash benches/scale.sh [SPP]
set -euo pipefail
cd "$(dirname "$0")/.."
spp=${1:-16}
cargo build -q --release -p inlay
cargo bench -q -p inlay-render --bench scale --no-run
echo "== pixels × samples (bunny_sky, $spp spp)"
for size in "576 432" "1152 864" "2304 1728"; do
  set -- $size
  cargo bench -q -p inlay-render --bench scale -- --spp "$spp" --width "$1" --height "$2"
done
echo "== triangles (bunny_sky, the bunny replaced by a sphere, 640×480, $spp spp)"
for t in 10000 100000 1000000 10000000; do
  cargo bench -q -p inlay-render --bench scale -- --spp "$spp" --triangles "$t"
done
echo "== 4K insertion (insert_bunny at 3840×2160, default sampling): peak resident memory"
out=$(mktemp -d "${TMPDIR:-/tmp}/inlay_4k.XXXXXX")
trap 'rm -rf "$out"' EXIT
# The scene at 3840×2160 (the same focal length in pixels ×6, the frame cropped to 16:9), and its
# plate: the local scene (no bunny) rendered at 4K.
python3 - "$out" <<'PY'
import json, os, sys
out = sys.argv[1]
src = os.path.abspath("../shared/bench/scenes/insert_bunny.json")
base = os.path.dirname(src)
s = json.load(open(src))
s["environment"]["path"] = os.path.join(base, s["environment"]["path"])
for o in s["objects"]:
    o["path"] = os.path.join(base, o["path"])
k = s["camera"]["K"]
k[0][0] *= 6; k[1][1] *= 6
k[0][2] = (k[0][2] + 0.5) * 6 - 0.5
k[1][2] = (k[1][2] + 0.5) * 4.5 - 0.5
s["camera"]["width"], s["camera"]["height"] = 3840, 2160
s["plate"] = os.path.join(out, "plate_4k.exr")
json.dump(s, open(os.path.join(out, "insert_4k.json"), "w"))
s["objects"] = []
json.dump(s, open(os.path.join(out, "plate_4k.json"), "w"))
PY
target/release/inlay render "$out/plate_4k.json" --spp 4 --out "$out/plate_4k.exr" --no-checkpoint
/usr/bin/time -f '{"max_rss_kb": %M, "wall_s": %e}' target/release/inlay insert "$out/insert_4k.json" \
  --out "$out/final_4k.exr" --exposure 1 --no-checkpoint --json
