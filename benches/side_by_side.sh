#!/usr/bin/env bash
# Side-by-side timing of inlay and Mitsuba 3 (multijitter) on the benchmark scenes, in one
# sitting, interleaved so that both see the same machine load.
#   PEERS_PY=/path/to/peers-venv/bin/python bash benches/side_by_side.sh [SPP] [PAIRS]
#   SCENES="a.json b.json" …  other scene files (benches/stress_scenes.sh makes some); the RMSE
#   against a reference is printed where ../shared/bench/refs/<name>.exr exists
# Needs ../shared/bench and the peers' venv (../shared/peers/setup.sh). Mitsuba reads the map
# as given (`--envmap-rows as-given`: the schema-placed map costs it 6–12 % variance), so its
# error is its noise alone, from two seeds: noise = RMS(a − b)/√2. inlay's is measured the same
# way, beside its RMSE against the reference. Each pair of seeds gives t@0.01 = t·(noise/0.01)²
# with t the mean render time of the pair. Mitsuba runs through benches/mitsuba_peer.py: the peer
# script with the schema's dielectric added.
set -euo pipefail
cd "$(dirname "$0")/.."
SPP=${1:-64}
PAIRS=${2:-2}
PY=${PEERS_PY:-../peers-venv/bin/python}
BENCH=../shared/bench
INLAY=target/release/inlay
OUT=${OUT:-target/side_by_side}
mkdir -p "$OUT"
cargo build --release -p inlay >/dev/null 2>&1
noise() { "$PY" - "$1" "$2" "${3:-}" <<'PY'
import os, sys, numpy as np, OpenEXR, Imath
def read(p):
    f = OpenEXR.InputFile(p); dw = f.header()['dataWindow']
    w, h = dw.max.x - dw.min.x + 1, dw.max.y - dw.min.y + 1
    ch = list(f.header()['channels'].keys())
    names = [c for c in ['R', 'G', 'B'] if c in ch] or [c for c in ch if c.split('.')[-1] in 'RGB'][:3]
    return np.stack([np.frombuffer(f.channel(c, Imath.PixelType(Imath.PixelType.FLOAT)), np.float32).reshape(h, w) for c in names], -1).astype(np.float64)
a, b = read(sys.argv[1]), read(sys.argv[2])
r = read(sys.argv[3]) if sys.argv[3] and os.path.isfile(sys.argv[3]) else None
rmse = np.sqrt(((0.5 * (a + b) - r) ** 2).mean()) if r is not None else float("nan")
print("%.6f %.6f" % (np.sqrt(((a - b) ** 2).mean() / 2), rmse))
PY
}
SCENES=${SCENES:-"$BENCH/scenes/sphere_sun.json $BENCH/scenes/bunny_sky.json $BENCH/scenes/teapot_mirror.json"}
for file in $SCENES; do
  scene=$(basename "$file" .json)
  for pair in $(seq 0 $((PAIRS - 1))); do
    ti=(); tm=()
    for seed in $((2 * pair)) $((2 * pair + 1)); do
      ti+=($("$INLAY" render "$file" --spp "$SPP" --seed "$seed" --no-checkpoint --json \
        --out "$OUT/inlay_${scene}_$seed.exr" 2>/dev/null | "$PY" -c "import json,sys; print(json.load(sys.stdin)['render_s'])"))
      tm+=($("$PY" benches/mitsuba_peer.py --scene "$file" --spp "$SPP" --seed "$seed" \
        --sampler multijitter --envmap-rows as-given --out "$OUT/mitsuba_${scene}_$seed.exr" 2>/dev/null \
        | "$PY" -c "import json,sys; print(json.loads(sys.stdin.read())['render_s_median'])"))
    done
    s0=$((2 * pair)); s1=$((2 * pair + 1))
    for who in inlay mitsuba; do
      if [ $who = inlay ]; then t="${ti[*]}"; else t="${tm[*]}"; fi
      read -r nz rm <<< "$(noise "$OUT/${who}_${scene}_$s0.exr" "$OUT/${who}_${scene}_$s1.exr" "$BENCH/refs/$scene.exr")"
      "$PY" -c "t=[float(x) for x in '$t'.split()]; m=sum(t)/2; n=$nz; print('%-7s %-14s seeds %d,%d  %5.2f %5.2f s  noise %.5f  (mean of the pair vs ref: RMSE %.5f)  t@0.01 %.2f s' % ('$who', '$scene', $s0, $s1, t[0], t[1], n, float('$rm'), m*(n/0.01)**2))"
    done
  done
done
