#!/usr/bin/env bash
# What pre-integration and jittered sampling cost and bring on the reference scene
# (scenes/bench-head.rhai, 512², all cores): each of the four combinations rendered
# 1 + FURTHER times in one process, ROUNDS alternating rounds, the fastest round's median
# further frame (this VM's neighbours only ever add time);
# and the RMSE of its 16-bit linear picture against plain sampling at 1/16 of the step.
# Writes the Markdown table into docs/performance.md (between its bench-sampling markers)
# and prints it.
#
#   scripts/bench-sampling.sh            # ROUNDS=9 FURTHER=5, about a minute
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${ROUNDS:-9}
FURTHER=${FURTHER:-5}
[ -e data/mricron/ch2.nii.gz ] || { echo "data missing: run scripts/fetch-sample-data.sh" >&2; exit 1; }
cargo build --release --locked -q -p brewster-cli -p brewster-metrics
B=target/release/brewster
C=target/release/compare
T=$(mktemp -d)
REPEAT=scenes/.bench-sampling-repeat.rhai
trap 'rm -rf "$T" "$REPEAT"' EXIT
sed "s/^render(\"bench-head\");/for i in 0..$((FURTHER + 1)) { render(\`bench-head-\${i}\`); }/" \
    scenes/bench-head.rhai > "$REPEAT"
names=(plain jittered pre-integrated both)
flags=("--no-preintegration --no-jitter" "--no-preintegration" "--no-jitter" "")
for r in $(seq 1 "$ROUNDS"); do
    for i in 0 1 2 3; do
        # shellcheck disable=SC2086
        "$B" render "$REPEAT" ${flags[$i]} --out-dir "$T/rep" --stats-json "$T/${names[$i]}-$r.json" 2>/dev/null
    done
done
for i in 0 1 2 3; do
    # shellcheck disable=SC2086
    "$B" render scenes/bench-head.rhai ${flags[$i]} --png16 -o "$T/${names[$i]}.png" 2>/dev/null
done
"$B" render scenes/bench-head.rhai --no-preintegration --no-jitter --step 0.03125 --png16 \
    -o "$T/reference.png" 2>/dev/null
for i in 0 1 2 3; do
    "$C" "$T/${names[$i]}.png" "$T/reference.png" > "$T/${names[$i]}-error.json"
done
python3 - "$T" "$ROUNDS" "$FURTHER" > "$T/table.md" <<'PY'
import json, statistics, sys, glob, os
t, rounds, further = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
med = statistics.median
names = ["plain", "jittered", "pre-integrated", "both"]
flag = {"plain": "`--no-preintegration --no-jitter`", "jittered": "`--no-preintegration`",
        "pre-integrated": "`--no-jitter`", "both": "the defaults"}
rows = {}
for n in names:
    runs = [json.load(open(f))["frames"] for f in sorted(glob.glob(f"{t}/{n}-[0-9]*.json"))]
    rows[n] = (min(med(f["wall_s"] for f in r[1:]) for r in runs),
               json.load(open(f"{t}/{n}-error.json"))["rmse"])
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
print(f"Measured by `scripts/bench-sampling.sh` ({rounds} alternating rounds, {further} further "
      f"frames each, the fastest round's median) on {os.cpu_count()} cores ({cpu}).\n")
print("| sampling | flags | further frame (s) | ÷ plain | RMSE | ÷ plain |")
print("|---|---|---:|---:|---:|---:|")
p_time, p_err = rows["plain"]
for n in names:
    s, e = rows[n]
    print(f"| {n} | {flag[n]} | {s:.3f} | {s / p_time:.2f} | {e:.5f} | {e / p_err:.2f} |")
PY
python3 - docs/performance.md "$T/table.md" <<'PY'
import sys
doc, table = sys.argv[1], open(sys.argv[2]).read()
text = open(doc).read()
start, end = "<!-- bench-sampling:start -->", "<!-- bench-sampling:end -->"
a, b = text.index(start), text.index(end) + len(end)
open(doc + ".tmp", "w").write(text[:a] + f"{start}\n{table}{end}" + text[b:])
PY
mv docs/performance.md.tmp docs/performance.md
cat "$T/table.md"
