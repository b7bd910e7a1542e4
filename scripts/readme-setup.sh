#!/usr/bin/env bash
# Prints the README's set-up block (the fenced sh block under "## Set up") exactly as a
# new user would paste it; `.ci/run` runs its output so the README cannot rot.
set -euo pipefail
cd "$(dirname "$0")/.."
block=$(awk '
  /^## Set up/            { section = 1; next }
  section && /^## /       { exit }
  section && /^```sh$/    { inside = 1; next }
  section && inside && /^```$/ { exit }
  section && inside       { print }
' README.md)
if [ -z "$block" ]; then
  echo "readme-setup: README.md has no \`\`\`sh block under '## Set up'" >&2
  exit 1
fi
printf '%s\n' "$block"
