#!/usr/bin/env bash
# The interactive viewer's figures (docs/viewer.md): API full and preview frames of
# scenes/bench-head.rhai at 512² against `brewster render`'s further frames of the same
# cameras, the same with two local slaves, and in headless Chromium the time from a
# pointer event to the first changed picture and the previews shown per second while
# dragging. Needs the sample data and chromium (scripts/fetch-sample-data.sh).
# BREWSTER_VIEW_BENCH_SCENE=path picks another scene.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test -q -p brewster-cli --test view measure_the_viewer -- --ignored --nocapture 2>&1 \
  | grep -E '^\||^In Chromium|^$' || true
