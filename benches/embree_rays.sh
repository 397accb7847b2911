#!/usr/bin/env bash
# inlay's BVH against Embree 3 on the same rays (bunny_sky's camera and shadow rays over its
# bunny, and over the bunny subdivided to 1.1M and 10M triangles), single rays, one thread.
# Needs Debian's libembree-dev (apt-get install libembree-dev) and ../shared.
# Usage: bash benches/embree_rays.sh [CASES] [RUNS]    e.g. bash benches/embree_rays.sh bunny,1m 3
set -euo pipefail
cd "$(dirname "$0")/.."
cases=${1:-bunny,1m,10m}
runs=${2:-3}
work=$(mktemp -d "${TMPDIR:-/tmp}/inlay_rays.XXXXXX")
trap 'rm -rf "$work"' EXIT
[ -f /usr/include/embree3/rtcore.h ] || { echo "libembree-dev is not installed (apt-get install libembree-dev)"; exit 1; }
gcc -O2 -Wall -o "$work/embree_rays" benches/embree/embree_rays.c -lembree3 -lm
echo "== inlay (cargo bench -p inlay-render --bench rays)"
cargo bench -q -p inlay-render --bench rays -- --out "$work" --cases "$cases" --runs "$runs" 2> "$work/inlay.jsonl"
cat "$work/inlay.jsonl"
for c in ${cases//,/ }; do
  for threads in 1 2; do
    echo "== Embree 3, $c, build on $threads thread(s), quality medium"
    "$work/embree_rays" "$work/$c.rays" --threads "$threads" --runs "$runs" --quality medium
  done
  echo "== Embree 3, $c, build on 1 thread, quality high"
  "$work/embree_rays" "$work/$c.rays" --threads 1 --runs "$runs" --quality high
done
