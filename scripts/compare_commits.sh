#!/usr/bin/env bash
# Before and after: time an older commit and this tree side by side, alternated, in one run on one device.
#
#   bash scripts/compare_commits.sh OLD_COMMIT cpu  [GRIDS]   # scripts/timing.py (RK2 steps, both schemes)
#   bash scripts/compare_commits.sh OLD_COMMIT cuda [GRIDS]   # scripts/benchmark.py part B (CUDA graphs)
#
# The old tree is `git archive`d into a temporary folder with kernels/ copied under warpcapsule/ (so it
# imports without installing) and run with PYTHONPATH; this tree runs as installed. Each side runs
# twice, alternating, and prints its ms per step. GRIDS defaults to 16x8,32x16 (cpu) or 64x32,128x64.
set -euo pipefail
old=${1:?usage: compare_commits.sh OLD_COMMIT cpu|cuda [GRIDS]}
dev=${2:-cpu}
grids=${3:-$([ "$dev" = cpu ] && echo 16x8,32x16 || echo 64x32,128x64)}
root=$(cd "$(dirname "$0")/.." && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
git -C "$root" archive "$old" | tar -x -C "$tmp"
cp -r "$tmp/kernels" "$tmp/warpcapsule/kernels"
cat > "$tmp/part_b.py" <<'PY'
import sys
tree, grids = sys.argv[1], [tuple(int(v) for v in g.split("x")) for g in sys.argv[2].split(",")]
sys.path.insert(0, tree + "/scripts")
import benchmark  # noqa: E402
benchmark.part_b("cuda:0", grids, ("fp64", "fp32"), [], graphs=(True,))
PY
for i in 1 2; do
  for side in old new; do
    if [ $side = old ]; then tree=$tmp; pp=$tmp${PYTHONPATH:+:$PYTHONPATH}; else tree=$root; pp=${PYTHONPATH:-}; fi
    echo "=== $side ($([ $side = old ] && echo "$old" || git -C "$root" rev-parse --short HEAD)), run $i"
    if [ "$dev" = cpu ]; then
      (cd "$tmp/.." && PYTHONPATH=$pp python "$tree/scripts/timing.py" --grids "$grids" --steps 40 | grep "ms/step" | grep -v "|")
    else
      (cd "$tmp/.." && PYTHONPATH=$pp python "$tmp/part_b.py" "$tree" "$grids" | grep "^B ")
    fi
  done
done
