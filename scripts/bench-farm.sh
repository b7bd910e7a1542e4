#!/usr/bin/env bash
# The farm's figures on this machine (docs/farm.md): load balance with one slave
# throttled to half speed (frames cut into regions: --split regions), parallel
# efficiency for 1 and 2 slaves (whole frames, the default for an animation), and data
# shipping for 4 slaves (regions) (one frame of the front view, a 36-frame orbit with a roomy and a tight
# memory budget). Real processes on loopback through `brewster cluster`.
#
#   scripts/bench-farm.sh            # prints markdown tables
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p brewster-cli
B=target/release/brewster
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
SIZE=(--width 320 --height 320)

secs() { python3 -c "import sys; print(f'{float(sys.argv[1]):.2f}')" "$1"; }
timed() { # run a command, print its wall seconds
  local s e; s=$(date +%s.%N); "$@" >/dev/null 2>&1; e=$(date +%s.%N)
  python3 -c "print(f'{$e - $s:.3f}')"
}

echo "## Load balance: two slaves, one throttled to half speed"
echo
$B cluster --slaves 2 --slave-threads 1 --slowdown 1,2 --split regions scenes/orbit.rhai --frames 0..11 \
  "${SIZE[@]}" --out-dir "$T/lb" --stats-json "$T/lb.json" >/dev/null 2>&1
python3 - "$T/lb.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))["farm"]
print("| frame | frame time (s) | ideal (s) | time ÷ ideal | rows of slave 1 |")
print("|---|---:|---:|---:|---:|")
ratios = []
for f in d["fields"]:
    if f["calibration"]:
        continue
    r = {s: reg for s, reg in f["regions"]}
    first = min(r)  # the first slave to join (either may be the throttled one)
    rows = r[first]["y1"] - r[first]["y0"]
    ratio = f["wall_s"] / f["ideal_s"] if f["ideal_s"] else float("nan")
    ratios.append(ratio)
    print(f"| {f['name']} | {f['wall_s']:.3f} | {f['ideal_s']:.3f} | {ratio:.2f} | {rows} of 320 |")
late = ratios[3:]
print()
print(f"Frames 3–11: mean time ÷ ideal = {sum(late)/len(late):.3f}, worst {max(late):.3f}.")
PY
echo
echo "## Parallel efficiency (12 frames of the orbit, 320², one render thread per slave)"
echo
t1=$(timed $B render scenes/orbit.rhai --frames 0..11 "${SIZE[@]}" --threads 1 --out-dir "$T/s1")
c1=$(timed $B cluster --slaves 1 --slave-threads 1 scenes/orbit.rhai --frames 0..11 "${SIZE[@]}" --out-dir "$T/c1")
c2=$(timed $B cluster --slaves 2 --slave-threads 1 scenes/orbit.rhai --frames 0..11 "${SIZE[@]}" --out-dir "$T/c2")
python3 - "$t1" "$c1" "$c2" <<'PY'
import sys
t1, c1, c2 = map(float, sys.argv[1:])
print("| run | whole process (s) | speed-up | efficiency |")
print("|---|---:|---:|---:|")
print(f"| brewster render --threads 1 | {t1:.2f} | 1.00 | 100 % |")
print(f"| cluster, 1 slave | {c1:.2f} | {t1/c1:.2f} | {100*t1/c1:.0f} % |")
print(f"| cluster, 2 slaves | {c2:.2f} | {t1/c2:.2f} | {100*t1/c2/2:.0f} % |")
PY
for f in "$T"/s1/*.png; do cmp -s "$f" "$T/c2/$(basename "$f")" || { echo "farm image differs: $f"; exit 1; }; done
echo
echo "## Data shipping, 4 slaves (phantom: 96 × 118 × 124 float voxels = 5.6 MB)"
echo
$B cluster --slaves 4 --slave-threads 1 scenes/side.rhai "${SIZE[@]}" --out-dir "$T/side" --stats-json "$T/side.json" >/dev/null 2>&1
$B cluster --slaves 4 --slave-threads 1 scenes/orbit.rhai --frames 0 "${SIZE[@]}" --out-dir "$T/o1" --stats-json "$T/o1.json" >/dev/null 2>&1
$B cluster --slaves 4 --slave-threads 1 --split regions scenes/orbit.rhai "${SIZE[@]}" --out-dir "$T/o36" --stats-json "$T/o36.json" >/dev/null 2>&1
$B cluster --slaves 4 --slave-threads 1 --slave-memory-mb 2 --split regions scenes/orbit.rhai "${SIZE[@]}" --out-dir "$T/o36t" --stats-json "$T/o36t.json" >/dev/null 2>&1
python3 - "$T" <<'PY'
import json, sys, os
T = sys.argv[1]
nz, size = 124, 96 * 118 * 124 * 4
print("| run | slices sent (sum over slaves) | ÷ volume | distinct slices per slave | wire bytes | ÷ volume bytes |")
print("|---|---:|---:|---|---:|---:|")
for name, f in [("front view, 1 frame", "side"), ("orbit frame 0 (oblique)", "o1"),
                ("orbit, 36 frames", "o36"), ("orbit, 36 frames, 2 MiB per slave", "o36t")]:
    d = json.load(open(os.path.join(T, f + ".json")))["farm"]
    sends = sum(s["slice_sends"] for s in d["slaves"])
    wire = sum(s["volume_bytes"] for s in d["slaves"])
    per = ", ".join(str(s["distinct_slices"]) for s in d["slaves"])
    print(f"| {name} | {sends} | {sends/nz:.2f} | {per} | {wire/1e6:.2f} MB | {wire/size:.2f} |")
d = json.load(open(os.path.join(T, "o36t.json")))["farm"]
worst = max(s["slice_sends"] / max(s["distinct_slices"], 1) for s in d["slaves"])
print()
print(f"Tight budget: each slice reached a slave at most {worst:.1f} times on average per slave over 36 frames.")
PY
echo
echo "## Distributed Shadow_Calculation (the orbit's shadow-casting light, 36 frames, 4 slaves)"
echo
$B cluster --slaves 4 --slave-threads 1 --split regions scenes/orbit.rhai "${SIZE[@]}" \
  --out-dir "$T/sh" --stats-json "$T/sh.json" >/dev/null 2>&1
$B render scenes/orbit.rhai "${SIZE[@]}" --out-dir "$T/shref" >/dev/null 2>&1
for f in "$T"/shref/*.png; do cmp -s "$f" "$T/sh/$(basename "$f")" || { echo "farm image differs: $f"; exit 1; }; done
python3 - "$T/sh.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
farm = d["farm"]
maps = farm["shadow_maps"]
states = [f["stages"]["shadow_calculation"] for f in d["frames"]]
print(f"Maps built: {len(maps)} for {len(states)} frames (stage: {states.count('ran')} ran, "
      f"{states.count('reused')} reused); 36 frames byte-identical to `brewster render`.")
for m in maps:
    tiles = (m["resolution"] + 31) // 32
    print(f"{m['name']}: {m['resolution']}² texels, {tiles * tiles} tiles, {m['bytes'] / 1e6:.2f} MB "
          f"compressed, split among {len(m['regions'])} slaves, built in {m['wall_s']:.3f} s.")
print()
print("| slave | map tiles received | of all | shadow bytes | voxel bytes |")
print("|---|---:|---:|---:|---:|")
n = sum(((m["resolution"] + 31) // 32) ** 2 for m in maps)
for s in farm["slaves"]:
    print(f"| {s['id']} | {s['shadow_tiles']} | {s['shadow_tiles'] / n:.0%} | "
          f"{s['shadow_bytes'] / 1e6:.2f} MB | {s['volume_bytes'] / 1e6:.2f} MB |")
PY
