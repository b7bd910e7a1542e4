#!/usr/bin/env bash
# Brewster against VTK's CPU ray caster on the same scene (issue 9): a reference scene in
# the JSON form of shared/bench/reference-scene.json (copied to scripts/vtk/), rendered by
# VTK (vtkFixedPointVolumeRayCastMapper, scripts/vtk/render_reference.py, from PyPI into
# target/vtk-venv on first use) and by Brewster (the scene script that
# scripts/vtk/brewster_scene.py writes from the same JSON; for the committed JSON that is
# scenes/bench-head.rhai, checked here to be up to date), runs alternating. Reports median
# first-frame, further-frame and whole-process times of both, their ratios, the SSIM
# between the two pictures, and each one's error against Brewster's converged reference.
# With the committed JSON it writes that section of docs/performance.md; with another one
# it only prints it.
#
#   scripts/bench-vtk.sh                                   # RUNS=5 by default
#   SCENE_JSON=my-scene.json VOL=path/to/volume.nii.gz scripts/bench-vtk.sh
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${RUNS:-5}
FURTHER=${FURTHER:-5}
DEFAULT_JSON=scripts/vtk/reference-scene.json
JSON=${SCENE_JSON:-$DEFAULT_JSON}
[ -r "$JSON" ] || { echo "$JSON: no such scene file" >&2; exit 1; }
# The volume: VOL, else the file of the JSON's name among the sample data
# (scripts/fetch-sample-data.sh), else the JSON's own path.
if [ -z "${VOL:-}" ]; then
    VOL=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1])).get("volume", ""))' "$JSON")
    [ -e "data/mricron/$(basename "$VOL")" ] && VOL=data/mricron/$(basename "$VOL")
fi
[ -e "$VOL" ] || { echo "$VOL missing: run scripts/fetch-sample-data.sh first, or set VOL" >&2; exit 1; }
VENV=target/vtk-venv
if [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c "import vtk" 2>/dev/null; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet vtk
fi
cargo build --release --locked -q -p brewster-cli -p brewster-metrics
B=target/release/brewster
T=$(mktemp -d)
# Brewster's scene, written from the JSON next to the committed scenes (the volume's path
# relative to scenes/, as the scripts there write it).
SCENE=scenes/.bench-vtk-scene.rhai
REPEAT=scenes/.bench-vtk-repeat.rhai
REFERENCE=scenes/.bench-vtk-reference.rhai
trap 'rm -rf "$T" "$SCENE" "$REPEAT" "$REFERENCE"' EXIT
REL_VOL=$(python3 -c 'import os,sys; print(os.path.relpath(sys.argv[1], "scenes"))' "$VOL")
python3 scripts/vtk/brewster_scene.py "$JSON" "$REL_VOL" > "$SCENE"
if [ "$JSON" = "$DEFAULT_JSON" ] && ! cmp -s "$SCENE" scenes/bench-head.rhai; then
    echo "scenes/bench-head.rhai is not what scripts/vtk/brewster_scene.py writes for $JSON:" >&2
    diff scenes/bench-head.rhai "$SCENE" >&2 || true
    echo "regenerate it: python3 scripts/vtk/brewster_scene.py $JSON $REL_VOL > scenes/bench-head.rhai" >&2
    exit 1
fi
# The same scene rendered 1 + FURTHER times in one process: first and further frames.
sed "s/^render(\"bench-head\");/for i in 0..$((FURTHER + 1)) { render(\`bench-head-\${i}\`); }/" \
    "$SCENE" > "$REPEAT"
grep -q 'for i in' "$REPEAT" || { echo "$SCENE: no render(\"bench-head\") line" >&2; exit 1; }

now() { date +%s.%N; }
for r in $(seq 1 "$RUNS"); do
    s=$(now)
    "$VENV/bin/python" scripts/vtk/render_reference.py "$JSON" "$VOL" "$T/vtk.png" "$FURTHER" > "$T/vtk-$r.json"
    e=$(now); echo "$s $e" > "$T/vtk-$r.process"
    s=$(now)
    "$B" render "$SCENE" -o "$T/brewster.png" 2>/dev/null
    e=$(now); echo "$s $e" > "$T/brewster-$r.process"
    "$B" render "$REPEAT" --out-dir "$T/rep" --stats-json "$T/rep-$r.json" 2>/dev/null
    # Like for like: equidistant samples read at the samples, as VTK's caster takes them.
    "$B" render "$REPEAT" --no-preintegration --no-jitter --out-dir "$T/rep-plain" \
        --stats-json "$T/plain-$r.json" 2>/dev/null
done
"$B" render "$SCENE" --no-preintegration --no-jitter -o "$T/brewster-plain.png" 2>/dev/null
# Brewster's converged reference: fine step, cubic reconstruction and gradient, 4×4 rays,
# rays followed until almost nothing is left of them.
sed 's/^set("min_transmittance", .*/set("min_transmittance", 1e-5);/' "$SCENE" > "$REFERENCE"
"$B" render "$REFERENCE" -o "$T/reference.png" --step 0.125 --interpolation cubic \
    --gradient cubic --antialias subsample:4 2>/dev/null
C=target/release/compare
"$C" "$T/brewster.png" "$T/vtk.png" > "$T/ssim.json"
"$C" "$T/brewster-plain.png" "$T/vtk.png" > "$T/ssim-plain.json"
"$C" "$T/brewster-plain.png" "$T/reference.png" > "$T/p-ref.json"
"$C" "$T/brewster.png" "$T/reference.png" > "$T/b-ref.json"
"$C" "$T/vtk.png" "$T/reference.png" > "$T/v-ref.json"

python3 - "$T" "$RUNS" "$FURTHER" > "$T/section.md" <<'PY'
import json, statistics, sys, glob, os, platform
t, runs, further = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
med = statistics.median
def proc(name):
    out = []
    for f in sorted(glob.glob(f"{t}/{name}-*.process")):
        s, e = map(float, open(f).read().split())
        out.append(e - s)
    return med(out)
vtk = [json.load(open(f)) for f in sorted(glob.glob(f"{t}/vtk-*.json"))]
reps = [json.load(open(f))["frames"] for f in sorted(glob.glob(f"{t}/rep-*.json"))]
v_first, v_further = med(x["first_s"] for x in vtk), med(x["further_s"] for x in vtk)
b_first = med(r[0]["wall_s"] for r in reps)
b_further = med(med(f["wall_s"] for f in r[1:]) for r in reps)
plain = [json.load(open(f))["frames"] for f in sorted(glob.glob(f"{t}/plain-*.json"))]
p_first = med(r[0]["wall_s"] for r in plain)
p_further = med(med(f["wall_s"] for f in r[1:]) for r in plain)
ssim_plain = json.load(open(f"{t}/ssim-plain.json"))
pref = json.load(open(f"{t}/p-ref.json"))
v_proc, b_proc = proc("vtk"), proc("brewster")
ssim = json.load(open(f"{t}/ssim.json"))
bref = json.load(open(f"{t}/b-ref.json"))
vref = json.load(open(f"{t}/v-ref.json"))
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
print(f"Measured by `scripts/bench-vtk.sh` ({runs} alternating runs, {further} further frames each) "
      f"on {os.cpu_count()} cores ({cpu}); VTK {vtk[0]['vtk']} from PyPI.\n")
print("| | VTK | Brewster | Brewster ÷ VTK | target |")
print("|---|---:|---:|---:|---|")
print(f"| first frame (s) | {v_first:.3f} | {b_first:.3f} | {b_first / v_first:.2f} | ≤ 1.0 |")
print(f"| further frames (s) | {v_further:.3f} | {b_further:.3f} | {b_further / v_further:.2f} | ≤ 1.0, then ≤ 0.5 |")
print(f"| whole process (s) | {v_proc:.3f} | {b_proc:.3f} | {b_proc / v_proc:.2f} | ≤ 0.5 |")
print(f"| first frame, plain sampling (s) | {v_first:.3f} | {p_first:.3f} | {p_first / v_first:.2f} | |")
print(f"| further frames, plain sampling (s) | {v_further:.3f} | {p_further:.3f} | {p_further / v_further:.2f} | |")
print()
print("Brewster's defaults pre-integrate the transfer function and jitter the samples; "
      "*plain sampling* (`--no-preintegration --no-jitter`) takes the samples as VTK's "
      "fixed-point caster does, the like-for-like comparison of speed.\n")
print(f"Same picture: SSIM(Brewster, VTK) = **{ssim['ssim']:.4f}** (PSNR {ssim['psnr']:.2f} dB), "
      f"both in linear output. Against Brewster's converged reference (step 0.125, cubic, "
      f"4×4 rays): Brewster RMSE {bref['rmse']:.4f} (SSIM {bref['ssim']:.4f}), "
      f"VTK RMSE {vref['rmse']:.4f} (SSIM {vref['ssim']:.4f}). Plain sampling: SSIM(Brewster, VTK) "
      f"{ssim_plain['ssim']:.4f}, RMSE against the reference {pref['rmse']:.4f}.\n")
print("![Brewster](bench/bench-head-brewster.png) ![VTK](bench/bench-head-vtk.png)\n")
print("*Left Brewster, right VTK: the reference scene.*")
PY
if [ "$JSON" != "$DEFAULT_JSON" ]; then
    # Another scene: the figures and where its two pictures are, docs left alone.
    mkdir -p target/bench-vtk
    cp "$T/brewster.png" target/bench-vtk/brewster.png
    cp "$T/vtk.png" target/bench-vtk/vtk.png
    cat "$T/section.md"
    echo "(pictures: target/bench-vtk/brewster.png, target/bench-vtk/vtk.png)"
    exit 0
fi
mkdir -p docs/bench
cp "$T/brewster.png" docs/bench/bench-head-brewster.png
cp "$T/vtk.png" docs/bench/bench-head-vtk.png
python3 - docs/performance.md "$T/section.md" <<'PY'
import sys
doc, sec = sys.argv[1], open(sys.argv[2]).read()
text = open(doc).read()
start, end = "<!-- bench-vtk:start -->", "<!-- bench-vtk:end -->"
block = f"{start}\n{sec}{end}"
if start in text:
    a, b = text.index(start), text.index(end) + len(end)
    text = text[:a] + block + text[b:]
else:
    text += f"\n## Brewster and VTK on the reference scene\n\n{block}\n"
open(doc + ".tmp", "w").write(text)
PY
mv docs/performance.md.tmp docs/performance.md
cat "$T/section.md"
