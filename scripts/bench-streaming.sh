#!/usr/bin/env bash
# Streaming benchmark (issue 3): render a generated 1 GiB raw volume (1024³ u8) at
# 512×512 with --memory-mb 64 and in core; report peak RSS (/usr/bin/time -v), frame and
# process times, and check that both images are identical. Prints a Markdown table.
# Usage: scripts/bench-streaming.sh [MEMORY_MB]   (needs ~6 GiB RAM for the in-core run)
set -euo pipefail
cd "$(dirname "$0")/.."
MB=${1:-64}
VOL=data/bench/volume-1g.raw
command -v /usr/bin/time >/dev/null || { echo "needs /usr/bin/time (apt-get install time)" >&2; exit 1; }
cargo build --release -q -p brewster-cli -p brewster-volume --example make_volume
mkdir -p data/bench out
[ -f "$VOL" ] || ./target/release/examples/make_volume "$VOL" 1024 1024 1024
run() { # name, extra flags...
  local name=$1; shift
  /usr/bin/time -v ./target/release/brewster render "$VOL" --raw-dims 1024,1024,1024 \
    --width 512 --height 512 -o "out/stream-$name.png" --stats-json "out/stream-$name.json" "$@" \
    2> "out/stream-$name.time"
  local rss wall frame
  rss=$(awk -F: '/Maximum resident/ {gsub(/ /,"",$2); printf "%.0f", $2/1024}' "out/stream-$name.time")
  wall=$(awk '/Elapsed \(wall clock\)/ {print $NF}' "out/stream-$name.time")
  frame=$(python3 -c "import json,sys; f=json.load(open('out/stream-$name.json'))['frames'][0]; print('%.2f s | %d | %d | %d | %d' % (f['wall_s'], f['block_slices'], f['passes'], f['peak_resident_slices'], f['blocks_loaded']))")
  echo "| $name | $rss MiB | $wall | $frame |"
}
echo "| run | peak RSS | process | frame | slices/block | passes | peak resident slices | blocks loaded |"
echo "|---|---|---|---|---|---|---|---|"
run "memory-${MB}mb" --memory-mb "$MB"
run in-core
if cmp -s out/stream-memory-${MB}mb.png out/stream-in-core.png; then
  echo; echo "Images identical (byte for byte)."
else
  echo; echo "IMAGES DIFFER" >&2; exit 1
fi
