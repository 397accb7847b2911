#!/usr/bin/env bash
# Side-by-side timing of inlay and Mitsuba 3 (multijitter) on the benchmark scenes, in one
# sitting, interleaved so that both see the same machine load.
#   PEERS_PY=/path/to/peers-venv/bin/python bash benches/side_by_side.sh [SPP] [RUNS]
# Needs ../shared/bench and the peers' venv (../shared/peers/setup.sh). Prints one line per
# run; `inlay bench --json` and render_mitsuba.py's JSON hold the details.
set -euo pipefail
cd "$(dirname "$0")/.."
SPP=${1:-64}
RUNS=${2:-3}
PY=${PEERS_PY:-../peers-venv/bin/python}
BENCH=../shared/bench
INLAY=target/release/inlay
OUT=${OUT:-target/side_by_side}
mkdir -p "$OUT"
cargo build --release -p inlay >/dev/null 2>&1
for scene in sphere_sun bunny_sky teapot_mirror; do
  for seed in $(seq 0 $((RUNS - 1))); do
    "$INLAY" bench --bench-dir "$BENCH" --scene "$scene" --spp "$SPP" --seed "$seed" --json \
      | "$PY" -c "import json,sys; r=json.load(sys.stdin)['results'][0]; print('inlay   %-14s seed %d  %6.2f s  RMSE %.5f  t@0.01 %.2f s' % (r['scene'], $seed, r['render_s_median'], r['rmse'], r['time_for_rmse_0_01_s']))"
    t=$("$PY" ../shared/peers/render_mitsuba.py --scene "$BENCH/scenes/$scene.json" --spp "$SPP" --seed "$seed" \
      --sampler multijitter --out "$OUT/mitsuba_${scene}_$seed.exr" 2>/dev/null \
      | "$PY" -c "import json,sys; print(json.loads(sys.stdin.read())['render_s_median'])")
    e=$("$PY" "$BENCH/tools/score.py" "$OUT/mitsuba_${scene}_$seed.exr" "$BENCH/refs/$scene.exr" \
      | "$PY" -c "import json,sys; print(json.loads(sys.stdin.read())['rmse'])")
    "$PY" -c "t=$t; e=$e; print('mitsuba %-14s seed %d  %6.2f s  RMSE %.5f  t@0.01 %.2f s' % ('$scene', $seed, t, e, t*(e/0.01)**2))"
  done
done
