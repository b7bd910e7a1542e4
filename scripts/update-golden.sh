#!/usr/bin/env bash
# Regenerates the golden images under tests/golden/ on purpose (after a change meant to
# alter pictures). Look at every changed image before committing, and name each in the
# commit message with the reason.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/fetch-sample-data.sh
# Start from none, so a renamed or removed case leaves no image behind.
rm -f tests/golden/*.png
BREWSTER_UPDATE_GOLDEN=1 cargo test --locked -p brewster-cli --test golden -- every_golden_image
cargo test --locked -p brewster-cli --test golden
git status --short tests/golden
