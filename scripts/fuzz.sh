#!/usr/bin/env bash
# Fuzz the wire decoder and every file loader (cargo-fuzz / libFuzzer), each for a
# bounded time, and report executions and crashes per target.
#
#   scripts/fuzz.sh [SECONDS] [JOBS] [TARGET...]   # defaults: 600 s each, 2 at a time, all
#
# cargo-fuzz passes nightly flags (-Zsanitizer); on a stable toolchain RUSTC_BOOTSTRAP=1
# lets them through. Seeds are in fuzz/corpus/TARGET (committed); what the fuzzer
# learns goes to fuzz/corpus-work (ignored); crashes to fuzz/artifacts/TARGET.
set -euo pipefail
cd "$(dirname "$0")/.."
SECS=${1:-600}
JOBS=${2:-2}
shift $(( $# > 2 ? 2 : $# )) || true
TARGETS=("$@")
[ ${#TARGETS[@]} -eq 0 ] && TARGETS=(wire nifti metaimage dicom mesh slices script)
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
export RUSTC_BOOTSTRAP=1
(cd fuzz && cargo fuzz build -O "${TARGETS[@]/#/}" >/dev/null 2>&1 || for t in "${TARGETS[@]}"; do cargo fuzz build -O "$t"; done)
mkdir -p fuzz/logs
run() {
  local t=$1
  rm -rf "fuzz/artifacts/$t"
  mkdir -p "fuzz/corpus-work/$t" "fuzz/artifacts/$t"
  cp -n fuzz/corpus/"$t"/* "fuzz/corpus-work/$t/" 2>/dev/null || true
  (cd fuzz && cargo fuzz run -O "$t" "corpus-work/$t" -- \
      -max_total_time="$SECS" -rss_limit_mb=4096 -timeout=20 -print_final_stats=1 \
      -artifact_prefix="artifacts/$t/") >"fuzz/logs/$t.log" 2>&1 || true
}
running=0
for t in "${TARGETS[@]}"; do
  run "$t" &
  running=$((running + 1))
  if [ "$running" -ge "$JOBS" ]; then wait -n; running=$((running - 1)); fi
done
wait
echo "| target | seconds | executions | exec/s | corpus | crashes |"
echo "|---|---:|---:|---:|---:|---:|"
for t in "${TARGETS[@]}"; do
  log="fuzz/logs/$t.log"
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo 0)
  rate=$(grep -o 'stat::average_exec_per_sec: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo 0)
  corpus=$(ls "fuzz/corpus-work/$t" | wc -l)
  crashes=$(ls "fuzz/artifacts/$t" 2>/dev/null | wc -l)
  echo "| $t | $SECS | ${execs:-0} | ${rate:-0} | $corpus | $crashes |"
done
