#!/usr/bin/env bash
# Install the public data sets of DESIGN §7 (Debian packages) and link them into the
# ignored data/ folder: data/mricron/ (Colin27 T1 head, AAL atlas) and data/itk/ (ITK
# example volumes); the headless browser the preview's end-to-end test drives (Debian's
# chromium), ffmpeg, which `--video` runs for formats other than GIF, and qemu-user, in
# which a test runs the binary on an emulated processor without AVX; pydicom's DICOM test
# files into data/pydicom/. Safe to run again;
# needs root (or sudo) for apt-get, and python3 with pip for the pydicom wheel.
set -euo pipefail
cd "$(dirname "$0")/.."
MRICRON=/usr/share/mricron/templates
ITK=/usr/share/doc/insighttoolkit5-examples/examples/Data
need=()
[ -f "$MRICRON/ch2.nii.gz" ] || need+=(mricron-data)
[ -f "$ITK/KmeansTest_T1UCharRaw.nii.gz" ] || need+=(insighttoolkit5-examples)
[ -x /usr/bin/chromium ] || need+=(chromium)
command -v ffmpeg >/dev/null || need+=(ffmpeg)
command -v qemu-x86_64 >/dev/null || need+=(qemu-user)
if [ ${#need[@]} -gt 0 ]; then
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO=sudo
  echo "fetch-sample-data: installing ${need[*]}" >&2
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi
mkdir -p data
ln -sfn "$MRICRON" data/mricron
ln -sfn "$ITK" data/itk
echo "fetch-sample-data: data/mricron -> $MRICRON, data/itk -> $ITK" >&2

# pydicom's test files (from its wheel on PyPI): MR_small.dcm and its RLE, JPEG 2000 and
# JPEG-LS twins, and a lossy JPEG, for the compressed-DICOM tests.
PYDICOM_VERSION=3.0.2
if [ ! -f data/pydicom/.version ] || [ "$(cat data/pydicom/.version)" != "$PYDICOM_VERSION" ]; then
  tmp=$(mktemp -d)
  python3 -m pip download -q --no-deps --only-binary :all: "pydicom==$PYDICOM_VERSION" -d "$tmp" >&2
  rm -rf data/pydicom && mkdir -p data/pydicom
  python3 - "$tmp"/pydicom-*.whl data/pydicom <<'PY'
import sys, zipfile, os
wheel, out = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    for name in z.namelist():
        base = os.path.basename(name)
        if "/data/test_files/" in name and base.endswith(".dcm") and (
            base.startswith("MR_small") or base.startswith("JPEG")
        ):
            with open(os.path.join(out, base), "wb") as f:
                f.write(z.read(name))
PY
  echo "$PYDICOM_VERSION" > data/pydicom/.version
  rm -rf "$tmp"
  echo "fetch-sample-data: data/pydicom <- pydicom $PYDICOM_VERSION test files" >&2
fi
