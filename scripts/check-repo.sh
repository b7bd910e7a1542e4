#!/usr/bin/env bash
# Repository hygiene, run by .ci/run: no tracked file over 5 MB (data sets come from
# scripts/fetch-sample-data.sh, wheels and builds from their registries, never from git).
set -euo pipefail
cd "$(dirname "$0")/.."
limit=$((5 * 1024 * 1024))
bad=0
while IFS= read -r -d '' f; do
  [ -f "$f" ] || continue
  size=$(stat -c %s "$f")
  if [ "$size" -gt "$limit" ]; then
    echo "check-repo: $f is $((size / 1024 / 1024)) MB, over the 5 MB limit for tracked files" >&2
    bad=1
  fi
done < <(git ls-files -z)
exit "$bad"
