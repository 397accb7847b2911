#!/usr/bin/env bash
# inlay's BVH against Embree 3 on the same rays (bunny_sky's camera and shadow rays over its
# bunny, and over the bunny subdivided to 1.1M and 10M triangles), single rays, one thread.
# Needs Debian's libembree-dev (apt-get install libembree-dev) and ../shared.
#
# Timings of one process move by up to a third on a shared guest, so the two sides alternate:
# REPS rounds of one inlay process (all cases) then one Embree process per case, each process
# keeping its best of RUNS; the summary gives each side's median over the rounds and the ratios.
# Usage: bash benches/embree_rays.sh [CASES] [RUNS] [REPS]    e.g. bash benches/embree_rays.sh bunny,1m 3 5
set -euo pipefail
cd "$(dirname "$0")/.."
cases=${1:-bunny,1m,10m}
runs=${2:-3}
reps=${3:-5}
work=$(mktemp -d "${TMPDIR:-/tmp}/inlay_rays.XXXXXX")
trap 'rm -rf "$work"' EXIT
[ -f /usr/include/embree3/rtcore.h ] || { echo "libembree-dev is not installed (apt-get install libembree-dev)"; exit 1; }
gcc -O2 -Wall -o "$work/embree_rays" benches/embree/embree_rays.c -lembree3 -lm
# The bench's executable (cargo bench -p inlay-render --bench rays), run directly in every round.
bin=$(cargo bench -p inlay-render --bench rays --no-run 2>&1 | sed -n 's/.*Executable .*(\(.*\)).*/\1/p' | tail -1)
[ -x "$bin" ] || { echo "could not build the rays bench"; exit 1; }
echo "== rays and inlay's answers ($bin)"
"$bin" --out "$work" --cases "$cases" --runs 1 2> /dev/null
for rep in $(seq "$reps"); do
  echo "== round $rep/$reps"
  "$bin" --cases "$cases" --runs "$runs" 2>> "$work/inlay.jsonl" | grep -v '^case'
  for c in ${cases//,/ }; do
    for threads in 1 2; do
      "$work/embree_rays" "$work/$c.rays" --threads "$threads" --runs "$runs" --quality medium >> "$work/embree.jsonl"
    done
  done
done
echo "== Embree 3 answers against inlay's (rays that differ: a hit against a miss, or distances 1e-4 apart)"
python3 - "$work/inlay.jsonl" "$work/embree.jsonl" <<'PY'
import json, statistics, sys
inlay = [json.loads(l) for l in open(sys.argv[1])]
embree = [json.loads(l) for l in open(sys.argv[2])]
med = lambda xs: statistics.median(xs)
print(f"{'case':<6} {'triangles':>10} {'side':<22} {'build s':>8} {'camera Mr/s':>12} {'shadow Mr/s':>12} {'differ':>7}")
for case in dict.fromkeys(r["case"] for r in inlay):
    ours = [r for r in inlay if r["case"] == case]
    n, cam, shd = ours[0]["triangles"], ours[0]["camera_rays"], ours[0]["shadow_rays"]
    rows = {"inlay": (med([min(r["build_s"]) for r in ours]), med([cam / min(r["camera_s"]) / 1e6 for r in ours]),
                      med([shd / min(r["shadow_s"]) / 1e6 for r in ours]), "")}
    for threads in (1, 2):
        theirs = [r for r in embree if r["triangles"] == n and r["threads"] == threads]
        rows[f"Embree, {threads}-thread build"] = (
            med([min(r["build_s"]) for r in theirs]), med([cam / min(r["camera_s"]) / 1e6 for r in theirs]),
            med([shd / min(r["shadow_s"]) / 1e6 for r in theirs]),
            f"{theirs[0]['camera_differ']}/{theirs[0]['shadow_differ']}")
    for side, (b, c, s, d) in rows.items():
        print(f"{case:<6} {n:>10} {side:<22} {b:>8.3f} {c:>12.2f} {s:>12.2f} {d:>7}")
    e1, e2, i = rows["Embree, 1-thread build"], rows["Embree, 2-thread build"], rows["inlay"]
    print(f"{case:<6} {'':>10} {'Embree faster per ray':<22} {'':>8} {e1[1] / i[1]:>11.2f}× {e1[2] / i[2]:>11.2f}×")
    print(f"{case:<6} {'':>10} {'inlay build / Embree 2t':<22} {i[0] / e2[0]:>7.2f}×")
print(f"medians over {len(inlay) // max(1, len(set(r['case'] for r in inlay)))} rounds of each process's best run")
PY
