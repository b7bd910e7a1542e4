#!/usr/bin/env bash
# The property tests with many more cases than CI runs, in release mode; prints how many
# properties ran with how many cases each, and the time.
#
#   scripts/proptest-long.sh [CASES]        # default 100000 cases per property
set -euo pipefail
cd "$(dirname "$0")/.."
CASES=${1:-100000}
export PROPTEST_CASES=$CASES
START=$(date +%s)
LOG=$(mktemp)
cargo test --release -q -p brewster-math -p brewster-geometry -p brewster-render \
  -p brewster-protocol -p brewster-farm --lib --tests 2>&1 | tee "$LOG" | grep -E "test result|FAILED|panicked" || true
END=$(date +%s)
PROPS=$(python3 - <<'PY'
import re, pathlib
names = []
for p in sorted(pathlib.Path("crates").rglob("*.rs")):
    s = p.read_text()
    for m in re.finditer(r"proptest!\s*\{", s):
        depth, i = 1, m.end()
        while depth and i < len(s):
            depth += {"{": 1, "}": -1}.get(s[i], 0)
            i += 1
        names += [f"{p}:{n}" for n in re.findall(r"fn\s+(\w+)\s*\(", s[m.end():i])]
print(len(names))
for x in names:
    print(x)
PY
)
echo
echo "properties: $(echo "$PROPS" | head -1), cases each: $CASES, wall time: $((END - START)) s"
echo "$PROPS" | tail -n +2 | sed 's/^/  /'
grep -q "FAILED" "$LOG" && exit 1 || exit 0
