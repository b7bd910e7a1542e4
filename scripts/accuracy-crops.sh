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
SCENE=scenes/bench-head.rhai
$B render "$SCENE" --png16 --no-jitter --no-preintegration --out-dir "$OUT/plain" >/dev/null
$B render "$SCENE" --png16 --out-dir "$OUT/defaults" >/dev/null
$B render "$SCENE" --png16 --no-jitter --no-preintegration --step 0.03125 --out-dir "$OUT/reference" >/dev/null
python3 - "$OUT" <<'PY'
import sys
import numpy as np
from PIL import Image, ImageDraw
out = sys.argv[1]
# The forehead, where the rings of equidistant sampling are widest (x, y, size).
X, Y, S, ZOOM = 176, 236, 96, 4
tiles = []
for name, label in [("plain", "plain sampling"), ("defaults", "defaults"), ("reference", "reference")]:
    a = np.asarray(Image.open(f"{out}/{name}/bench-head.png")).astype(np.float64) / 65535.0
    a = a[..., :3] if a.ndim == 3 else np.repeat(a[..., None], 3, axis=2)
    # The scene writes linear values (as VTK does): shown here in sRGB.
    s = np.where(a <= 0.0031308, 12.92 * a, 1.055 * np.power(a, 1 / 2.4) - 0.055)
    crop = (np.clip(s[Y:Y + S, X:X + S], 0, 1) * 255 + 0.5).astype(np.uint8)
    tile = Image.fromarray(crop).resize((S * ZOOM, S * ZOOM), Image.NEAREST)
    ImageDraw.Draw(tile).text((8, 8), label, fill=(255, 255, 0))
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
