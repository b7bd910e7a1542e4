#!/usr/bin/env bash
# The picture strip of docs/accuracy.md: a 4× crop of the reference scene
# (scenes/bench-head.rhai, 512²) rendered with plain equidistant sampling, with the
# defaults (pre-integrated, jittered) and as the converged reference (step 1/16 of the
# scene's, plain), side by side in docs/accuracy-crops.png.
#
#   scripts/accuracy-crops.sh        # needs scripts/fetch-sample-data.sh's data
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=target/accuracy/crops
mkdir -p "$OUT"
cargo build --release --locked -p brewster-cli
B=./target/release/brewster
# The scene as it is but written in sRGB, to be looked at (it writes linear values for the
# comparison with VTK).
SCENE=scenes/.accuracy-crops.rhai
trap 'rm -f "$SCENE"' EXIT
grep -v '^set("encoding", "linear");' scenes/bench-head.rhai > "$SCENE"
$B render "$SCENE" --no-jitter --no-preintegration --out-dir "$OUT/plain" >/dev/null
$B render "$SCENE" --out-dir "$OUT/defaults" >/dev/null
$B render "$SCENE" --no-jitter --no-preintegration --step 0.03125 --out-dir "$OUT/reference" >/dev/null
python3 - "$OUT" <<'PY'
import sys
import numpy as np
from PIL import Image, ImageDraw
out = sys.argv[1]
# The forehead, where the rings of equidistant sampling are widest (x, y, size).
X, Y, S, ZOOM = 176, 236, 96, 4
tiles = []
for name, label in [("plain", "plain sampling"), ("defaults", "defaults"), ("reference", "reference")]:
    a = np.asarray(Image.open(f"{out}/{name}/bench-head.png").convert("RGB"))
    crop = a[Y:Y + S, X:X + S]
    tile = Image.fromarray(crop).resize((S * ZOOM, S * ZOOM), Image.NEAREST)
    d = ImageDraw.Draw(tile)
    d.rectangle((4, 4, 8 + 7 * len(label), 20), fill=(0, 0, 0))
    d.text((8, 7), label, fill=(255, 255, 255))
    tiles.append(tile)
strip = Image.new("RGB", (sum(t.width for t in tiles) + 8 * (len(tiles) - 1), tiles[0].height))
x = 0
for t in tiles:
    strip.paste(t, (x, 0))
    x += t.width + 8
strip.save("docs/accuracy-crops.png.tmp", format="PNG", optimize=True)
PY
mv docs/accuracy-crops.png.tmp docs/accuracy-crops.png
echo "wrote docs/accuracy-crops.png"
