#!/usr/bin/env bash
# The Python package's tests (crates/python/tests, pytest), run by .ci/run. A virtual
# environment is made here (target/python-venv) with the test tools from PyPI; the
# package is installed as a user installs it (`pip install ./crates/python`: maturin
# builds it in the workspace's target directory, reusing the release builds of the other
# crates), the binary it is compared with is built, then pytest runs.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=${BREWSTER_VENV:-target/python-venv}
if [ ! -x "$venv/bin/python" ]; then
  "${PYTHON:-python3}" -m venv "$venv"
fi
pip() { "$venv/bin/python" -m pip --disable-pip-version-check "$@"; }
pip install --quiet pytest nibabel SimpleITK pypng
pip install --quiet --force-reinstall --no-deps ./crates/python
cargo build --release --locked
"$venv/bin/python" -m pytest -q crates/python/tests "$@"
