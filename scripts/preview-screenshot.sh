#!/usr/bin/env bash
# The preview page in headless Chromium, mid-render (docs/preview.png): a 2-slave cluster
# renders the orbit at 320², one slave slowed down so regions arrive visibly apart; the
# screenshot is taken once the first frame is complete.
#
#   scripts/preview-screenshot.sh [OUT.png]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-docs/preview.png}
cargo build --release --locked -q -p brewster-cli
B=target/release/brewster
T=$(mktemp -d)
PORT=${PORT:-8765}
"$B" cluster --slaves 2 --slave-threads 1 --slowdown 1,3 scenes/orbit.rhai --frames 0..11 \
  --out-dir "$T/out" --preview "127.0.0.1:$PORT" --preview-linger 30 2> "$T/log" &
PID=$!
trap 'kill $PID 2>/dev/null; rm -rf "$T"' EXIT
# Wait (bounded) for the first frame on disk, then for the third frame to be under way.
for _ in $(seq 1 600); do [ -e "$T/out/orbit-02.png" ] && break; sleep 0.1; done
chromium --headless --no-sandbox --disable-gpu --hide-scrollbars --window-size=1200,560 \
  --user-data-dir="$T/profile" --timeout=4000 --screenshot="$OUT" "http://127.0.0.1:$PORT/" 2>/dev/null
echo "wrote $OUT"
