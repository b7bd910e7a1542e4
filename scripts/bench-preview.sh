#!/usr/bin/env bash
# What watching costs (issue 10): the same 2-slave cluster render of the orbit (320²,
# 12 frames) without --preview, with --preview and nobody watching, and with a headless
# Chromium page open on it the whole time; runs alternate; medians of the whole process.
#
#   RUNS=5 scripts/bench-preview.sh
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${RUNS:-5}
cargo build --release --locked -q -p brewster-cli
B=target/release/brewster
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
ARGS=(cluster --slaves 2 --slave-threads 1 scenes/orbit.rhai --frames 0..11 --width 320 --height 320)
now() { date +%s.%N; }
for r in $(seq 1 "$RUNS"); do
  s=$(now); "$B" "${ARGS[@]}" --out-dir "$T/a$r" 2>/dev/null; e=$(now)
  echo "off $(python3 -c "print($e - $s)")" >> "$T/times"
  s=$(now); "$B" "${ARGS[@]}" --out-dir "$T/b$r" --preview 127.0.0.1:8766 2>/dev/null; e=$(now)
  echo "unwatched $(python3 -c "print($e - $s)")" >> "$T/times"
  # A browser on the page for the whole render (it reconnects until the server is up).
  ( for _ in $(seq 1 50); do
      /usr/bin/time -o "$T/cpu$r" -f "%U %S" chromium --headless --no-sandbox --disable-gpu \
        --user-data-dir="$T/p$r" --timeout=60000 --dump-dom http://127.0.0.1:8767/ >/dev/null 2>&1 \
        && break
      sleep 0.1
    done ) &
  W=$!
  s=$(now); "$B" "${ARGS[@]}" --out-dir "$T/c$r" --preview 127.0.0.1:8767 2>/dev/null; e=$(now)
  echo "watched $(python3 -c "print($e - $s)")" >> "$T/times"
  kill $W 2>/dev/null || true; wait $W 2>/dev/null || true
  for f in "$T/a$r"/*.png; do
    cmp -s "$f" "$T/b$r/$(basename "$f")" && cmp -s "$f" "$T/c$r/$(basename "$f")" \
      || { echo "preview changed a frame: $f" >&2; exit 1; }
  done
done
cat "$T"/cpu* 2>/dev/null | awk '{print "browser_cpu", $1 + $2}' >> "$T/times"
python3 - "$T/times" <<'PY'
import statistics, sys
t = {}
for line in open(sys.argv[1]):
    k, v = line.split()
    t.setdefault(k, []).append(float(v))
off = statistics.median(t["off"])
print("| run | median whole process (s) | runs | spread (s) | vs off |")
print("|---|---:|---:|---:|---:|")
for k in ["off", "unwatched", "watched"]:
    v = t[k]
    m = statistics.median(v)
    print(f"| {k} | {m:.3f} | {len(v)} | {min(v):.3f}–{max(v):.3f} | {m / off:.3f} |")
if "browser_cpu" in t:
    print(f"\nThe watching browser itself used {statistics.median(t['browser_cpu']):.2f} s of CPU "
          f"(median; user + system, all its processes) on the same two cores.")
PY
