#!/usr/bin/env bash
# Before/after timing of two inlay commits, interleaved in one sitting: `inlay bench` (64 spp,
# one seed a round) and the wall time of `inlay insert` on insert_bunny; then whether the two
# insert_bunny finals are byte-identical.
#   bash benches/before_after.sh BASE_COMMIT [ROUNDS]
# Builds BASE_COMMIT in a worktree under target/before_after/ (its own target dir) and the
# working tree as it is. Needs ../shared/bench.
set -euo pipefail
cd "$(dirname "$0")/.."
BASE=${1:?usage: before_after.sh BASE_COMMIT [ROUNDS]}
ROUNDS=${2:-3}
BENCH=../shared/bench
WORK=target/before_after
mkdir -p "$WORK"
[ -d "$WORK/base" ] || git worktree add -f "$WORK/base" "$BASE" >/dev/null
git -C "$WORK/base" checkout -q --detach "$BASE"
(cd "$WORK/base" && CARGO_TARGET_DIR="$PWD/target" cargo build --release -p inlay >/dev/null 2>&1)
cargo build --release -p inlay >/dev/null 2>&1
for round in $(seq 1 "$ROUNDS"); do
  for who in base new; do
    bin=target/release/inlay
    [ "$who" = base ] && bin="$WORK/base/target/release/inlay"
    "$bin" bench --bench-dir "$BENCH" --runs 1 --seed $((round - 1)) --json 2>/dev/null | python3 -c "
import json, sys
for r in json.load(sys.stdin)['results']:
    print('$who round $round %-14s %6.2f s  RMSE %.5f' % (r['scene'], r['render_s_median'], r['rmse']))"
    start=$(date +%s.%N)
    "$bin" insert "$BENCH/scenes/insert_bunny.json" --out "$WORK/insert_$who.exr" >/dev/null 2>&1
    end=$(date +%s.%N)
    python3 -c "print('$who round $round %-14s %6.2f s  (insert, wall)' % ('insert_bunny', $end - $start))"
  done
done
cmp "$WORK/insert_base.exr" "$WORK/insert_new.exr" && echo "insert_bunny finals byte-identical"
