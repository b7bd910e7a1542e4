#!/usr/bin/env bash
# The farm's overhead on an animation of short frames (issue 30's targets): a 48-frame
# orbit of scenes/orbit.rhai at 256² with its shadow-casting light, whole processes,
# alternating runs (fresh output directories: a farm run skips frames its manifest
# lists), the fastest of ROUNDS each (this VM's neighbours only ever add time):
#   render (all cores)        against  cluster --slaves 1
#   render --threads 2        against  cluster --slaves 2 --slave-threads 1
# and every farm frame compared byte for byte with the stand-alone ones.
#
#   scripts/bench-farm-animation.sh        # ROUNDS=5, about two minutes
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${ROUNDS:-5}
cargo build --release --locked -q -p brewster-cli
B=target/release/brewster
T=$(mktemp -d)
SCENE=scenes/.bench-farm-animation.rhai
trap 'rm -rf "$T" "$SCENE"' EXIT
sed -e 's/for i in 0\.\.36 {/for i in 0..48 {/' -e 's/let angle = 10 \* i;/let angle = 7.5 * i;/' \
    scenes/orbit.rhai > "$SCENE"
SIZE=(--width 256 --height 256)
secs() { # wall seconds of a command
  local s e; s=$(date +%s.%N); "$@" >/dev/null 2>&1; e=$(date +%s.%N)
  python3 -c "print(f'{$e - $s:.3f}')"
}
declare -A best
names=(render cluster1 render2 cluster2)
for r in $(seq 1 "$ROUNDS"); do
  rm -rf "$T"/out-*
  t=(
    "$(secs "$B" render "$SCENE" "${SIZE[@]}" --out-dir "$T/out-render")"
    "$(secs "$B" cluster --slaves 1 "$SCENE" "${SIZE[@]}" --out-dir "$T/out-cluster1")"
    "$(secs "$B" render --threads 2 "$SCENE" "${SIZE[@]}" --out-dir "$T/out-render2")"
    "$(secs "$B" cluster --slaves 2 --slave-threads 1 "$SCENE" "${SIZE[@]}" --out-dir "$T/out-cluster2")"
  )
  for i in 0 1 2 3; do
    n=${names[$i]}
    best[$n]=$(python3 -c "import sys; a=sys.argv[1]; b=float(sys.argv[2]); print(b if a=='' else min(float(a), b))" "${best[$n]:-}" "${t[$i]}")
  done
done
for d in cluster1 cluster2; do
  for f in "$T"/out-render/*.png; do
    cmp -s "$f" "$T/out-$d/$(basename "$f")" || { echo "$d: $(basename "$f") differs" >&2; exit 1; }
  done
done
n=$(ls "$T"/out-render/*.png | wc -l)
echo "| run | fastest of $ROUNDS (s) | against stand-alone |"
echo "|---|---:|---:|"
python3 - "${best[render]}" "${best[cluster1]}" "${best[render2]}" "${best[cluster2]}" <<'PY'
import sys
r, c1, r2, c2 = map(float, sys.argv[1:])
print(f"| `render` (2 threads) | {r:.2f} | 1.00 |")
print(f"| `cluster --slaves 1` | {c1:.2f} | {c1 / r:.2f} |")
print(f"| `render --threads 2` | {r2:.2f} | 1.00 |")
print(f"| `cluster --slaves 2 --slave-threads 1` | {c2:.2f} | {c2 / r2:.2f} |")
PY
echo
echo "$n frames, every farm frame byte-identical to the stand-alone one."
