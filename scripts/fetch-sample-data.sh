#!/usr/bin/env bash
# Install the public data sets of DESIGN §7 (Debian packages) and link them into the
# ignored data/ folder: data/mricron/ (Colin27 T1 head, AAL atlas) and data/itk/ (ITK
# example volumes); and the headless browser the preview's end-to-end test drives
# (Debian's chromium). Safe to run again; needs root (or sudo) for apt-get.
set -euo pipefail
cd "$(dirname "$0")/.."
MRICRON=/usr/share/mricron/templates
ITK=/usr/share/doc/insighttoolkit5-examples/examples/Data
need=()
[ -f "$MRICRON/ch2.nii.gz" ] || need+=(mricron-data)
[ -f "$ITK/KmeansTest_T1UCharRaw.nii.gz" ] || need+=(insighttoolkit5-examples)
[ -x /usr/bin/chromium ] || need+=(chromium)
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
