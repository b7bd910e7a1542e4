"""A `Scene` built call by call renders as the script of the same calls does through
`brewster render`; arrays stand for files; errors carry the scene language's messages;
Jupyter display; the GIL is released while rendering; an array is copied once."""

import json
import subprocess
import sys
import threading

import nibabel as nib
import numpy as np
import pytest

import brewster
from conftest import ROOT, assert_same_picture, cli_render, read_png

SCRIPT = """
let head = phantom_head(#{ dims: [48, 56, 48] });
preset(head, "ct-bone");
material("steel", #{ color: [0.8, 0.8, 0.9], specular: 0.6 });
material("glass", #{ color: [0.3, 0.6, 1.0], opacity: 0.4 });
let a = sphere([0, -70, 20], 14, "steel");
let b = box([-8, -90, 10], [8, -50, 30], "steel");
let c = difference(a, b);
cutting(sphere([0, -60, 40], 30, "glass"), #{ allow: ["steel"] });
cylinder([30, -80, -20], [30, -40, -20], 5, "glass");
clip_plane([0, 0, 30], [0, 0, 1]);
camera(#{ from: [120, -420, 160], at: [0, 0, 0], fov: 28 });
light(#{ dir: [-1, 1, -1], shadows: true });
set("step", 0.75);
render("built");
"""


def build(scene):
    head = scene.phantom_head(dims=[48, 56, 48])
    scene.preset(head, "ct-bone")
    scene.material("steel", color=[0.8, 0.8, 0.9], specular=0.6)
    scene.material("glass", color=[0.3, 0.6, 1.0], opacity=0.4)
    a = scene.sphere([0, -70, 20], 14, "steel")
    b = scene.box([-8, -90, 10], [8, -50, 30], "steel")
    scene.difference(a, b)
    scene.cutting(scene.sphere([0, -60, 40], 30, "glass"), allow=["steel"])
    scene.cylinder([30, -80, -20], [30, -40, -20], 5, "glass")
    scene.clip_plane([0, 0, 30], [0, 0, 1])
    scene.camera(from_=[120, -420, 160], at=[0, 0, 0], fov=28)
    scene.light(dir=[-1, 1, -1], shadows=True)
    scene.set("step", 0.75)


def test_a_scene_built_call_by_call_equals_its_script_through_the_cli(tmp_path):
    (tmp_path / "built.rhai").write_text(SCRIPT)
    cli_render([tmp_path / "built.rhai", "--out-dir", tmp_path, "--width", "180", "--height", "140"], tmp_path)
    s = brewster.Scene()
    build(s)
    img = s.render("built", width=180, height=140)
    assert isinstance(img, brewster.Image) and img.name == "built"
    assert_same_picture(np.asarray(img), read_png(tmp_path / "built.png"), "Scene against script")
    # Rendering again (the prepared volume and shadow maps reused) gives the same bits.
    again = s.render("built", width=180, height=140)
    assert_same_picture(again.array, img.array, "second render")


def test_arrays_stand_for_files_in_a_scene(tmp_path):
    # A volume from numpy and a mesh from numpy against the files nibabel and a writer make.
    i, j, k = np.mgrid[0:32, 0:30, 0:28]
    arr = (200 * np.exp(-((i - 16) ** 2 + (j - 15) ** 2 + (k - 14) ** 2) / 50.0)).astype(np.float32)
    affine = np.array([[-1.2, 0, 0, 20], [0, 1.1, 0, -15], [0, 0, 1.3, -18], [0, 0, 0, 1]])
    nib.save(nib.Nifti1Image(arr, affine), tmp_path / "vol.nii.gz")
    verts = np.array([[-30, -40, -10], [30, -40, -10], [0, -40, 30], [0, -70, 5]], np.float64)
    faces = np.array([[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0]])
    with open(tmp_path / "tet.obj", "w") as f:
        for v in verts:
            f.write(f"v {v[0]} {v[1]} {v[2]}\n")
        for t in faces + 1:
            f.write(f"f {t[0]} {t[1]} {t[2]}\n")
    script = """
set("world", "ras");
let v = load_volume("vol.nii.gz");
transfer(v, #{ opacity: [[20, 0], [120, 0.6], [200, 1]], color: [[20, [1, 0.5, 0.3]], [200, [1, 1, 0.9]]] });
material("red", #{ color: [1, 0.2, 0.2] });
load_mesh("tet.obj", "red", #{ translate: [0, 0, 5], scale: 0.8 });
camera(#{ from: [200, 300, 120], at: [0, 0, 0], up: [0, 0, 1] });
render("arrays");
"""
    (tmp_path / "arrays.rhai").write_text(script)
    cli_render([tmp_path / "arrays.rhai", "--out-dir", tmp_path, "--width", "150", "--height", "150"], tmp_path)
    s = brewster.Scene(base_dir=tmp_path)
    s.set("world", "ras")
    v = s.volume(arr, affine=affine)
    s.transfer(v, opacity=[[20, 0], [120, 0.6], [200, 1]], color=[[20, [1, 0.5, 0.3]], [200, [1, 1, 0.9]]])
    s.material("red", color=[1, 0.2, 0.2])
    s.mesh(verts, faces, "red", translate=[0, 0, 5], scale=0.8)
    s.camera(from_=[200, 300, 120], at=[0, 0, 0], up=[0, 0, 1])
    got = s.render("arrays", width=150, height=150)
    assert_same_picture(got.array, read_png(tmp_path / "arrays.png"), "arrays against files")


def test_scene_errors_carry_the_scene_languages_messages():
    s = brewster.Scene()
    with pytest.raises(brewster.ScriptError, match="unknown material 'bone'"):
        s.sphere([0, 0, 0], 5, "bone")
    with pytest.raises(brewster.ScriptError, match="unknown material option 'colour'"):
        s.material("skin", colour=[1, 1, 1])
    with pytest.raises(brewster.ScriptError, match="step"):
        s.set("step", -1)
    with pytest.raises(brewster.ScriptError) as e:
        s.run("let x = 1;\nsphere([0, 0, 0], 5, \"nothing\");")
    assert e.value.line == 2 and "unknown material 'nothing'" in str(e.value)
    with pytest.raises(brewster.ScriptError, match="not a function name"):
        s.call("render(1); x")
    with pytest.raises(brewster.BrewsterError, match="no frame"):
        s.render_frames()
    with pytest.raises(ValueError, match="face 0 names vertex 7"):
        s.material("red")
        s.mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 7]], "red")


def test_frames_recorded_render_in_order_as_an_animation():
    s = brewster.Scene()
    head = s.phantom_head(dims=[32, 36, 32])
    s.preset(head, "ct-bone")
    for n in range(3):
        s.camera(from_=[400 * np.sin(n), -400 * np.cos(n), 50], at=[0, 0, 0])
        s.frame(f"turn-{n}")
    frames = s.render_frames(width=64, height=64)
    assert isinstance(frames, brewster.Frames)
    assert [f.name for f in frames] == ["turn-0", "turn-1", "turn-2"]
    assert np.any(frames[0].array != frames[1].array)
    html = frames._repr_html_()
    assert html.count("<img") == 3
    assert set(frames.arrays()) == {"turn-0", "turn-1", "turn-2"}


def test_jupyter_shows_the_picture_it_holds(tmp_path):
    img = brewster.Scene()
    head = img.phantom_head(dims=[32, 36, 32])
    img.preset(head, "ct-bone")
    pic = img.render(width=80, height=60)
    data = pic._repr_png_()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    (tmp_path / "shown.png").write_bytes(data)
    assert_same_picture(read_png(tmp_path / "shown.png"), pic.array, "_repr_png_")
    pic.save(tmp_path / "saved.png")
    assert_same_picture(read_png(tmp_path / "saved.png"), pic.array, "save")
    sixteen = img.render(width=40, height=30, png16=True)
    (tmp_path / "16.png").write_bytes(sixteen._repr_png_())
    assert_same_picture(read_png(tmp_path / "16.png"), sixteen.array, "16-bit _repr_png_")


def test_rendering_releases_the_gil():
    # While another thread renders, this one keeps running Python: with the GIL held
    # it could not run at all until the render returned.
    i, j, k = np.mgrid[0:96, 0:96, 0:96]
    arr = (250 * ((i - 48) ** 2 + (j - 48) ** 2 + (k - 48) ** 2 < 40**2)).astype(np.uint8)
    vol = brewster.Volume(arr)
    result = {}

    def work():
        try:
            result["img"] = brewster.render_volume(vol, width=384, height=384, threads=1)
        except BaseException as e:  # reported below, never left hanging
            result["error"] = e

    counted = 0
    t = threading.Thread(target=work)
    t.start()
    while t.is_alive():
        counted += 1
    t.join()
    assert "img" in result, result.get("error")
    assert counted > 1000, counted


def test_a_scene_stays_on_the_thread_that_made_it():
    s = brewster.Scene()
    caught = {}

    def other():
        try:
            s.material("x")
        except BaseException as e:
            caught["e"] = e

    t = threading.Thread(target=other)
    t.start()
    t.join(timeout=60)
    assert "e" in caught and "thread" in str(caught["e"])


def test_an_array_is_copied_once(tmp_path):
    # Peak resident memory of a fresh interpreter while it makes a Volume of a 256 MiB
    # array: one copy more, not two.
    code = """
import json, numpy as np, brewster
def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024
a = np.ones((512, 512, 512), np.uint16)
a[0, 0, 0] = 7
before = status("VmRSS")
open("/proc/self/clear_refs", "w").write("5")  # the high-water mark starts again here
v = brewster.Volume(a, spacing=(1, 1, 1))
print(json.dumps({"array": a.nbytes, "before": before, "after": status("VmHWM")}))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    r = json.loads(out.stdout)
    grew = r["after"] - r["before"]
    assert 0.9 * r["array"] < grew < 1.25 * r["array"], r
