"""`render_script` equals `brewster render` of the same script, pixel for pixel."""

import pathlib

import numpy as np
import pytest

import brewster
from conftest import ROOT, assert_same_picture, cli_render, read_png, run_cli

SCENES = ROOT / "scenes"


@pytest.mark.parametrize(
    "scene, options",
    [
        ("hybrid.rhai", ["--width", "200", "--height", "150"]),
        ("side.rhai", ["--width", "160", "--height", "160"]),
        ("head.rhai", ["--width", "160", "--height", "160"]),
        ("mni.rhai", ["--width", "160", "--height", "160"]),
        ("bench-head.rhai", ["--width", "128", "--height", "128"]),
        ("orbit.rhai", ["--frames", "0..2", "--width", "96", "--height", "96"]),
    ],
)
def test_shipped_scenes_equal_the_cli(tmp_path, scene, options):
    cli_render([SCENES / scene, "--out-dir", tmp_path, *options], tmp_path)
    kw = {}
    it = iter(options)
    for flag, value in zip(it, it):
        kw[flag[2:]] = value
    frames = kw.pop("frames", None)
    got = brewster.render_script(SCENES / scene, frames=frames, **{k: int(v) for k, v in kw.items()})
    files = sorted(tmp_path.glob("*.png"))
    assert sorted(got) == [f.stem for f in files]
    for f in files:
        assert got[f.stem].dtype == np.uint8 and got[f.stem].shape[2] == 3
        assert_same_picture(got[f.stem], read_png(f), f"{scene} {f.stem}")


def test_sixteen_bit_linear_output_equals_the_cli(tmp_path):
    scene = SCENES / "hybrid.rhai"
    cli_render([scene, "--out-dir", tmp_path, "--width", "120", "--height", "90", "--png16", "--linear"], tmp_path)
    got = brewster.render_script(scene, width=120, height=90, png16=True, linear=True)
    want = read_png(tmp_path / "hybrid.png")
    assert want.dtype == np.uint16
    assert_same_picture(got["hybrid"], want, "png16 linear")
    # The 8-bit sRGB picture is another one.
    eight = brewster.render_script(scene, width=120, height=90)["hybrid"]
    assert eight.dtype == np.uint8


def test_stereo_fields_and_depth_maps_come_back_by_file_stem(tmp_path):
    scene = SCENES / "hybrid.rhai"
    args = ["--width", "96", "--height", "72", "--stereo", "separate", "--depth-maps"]
    cli_render([scene, "--out-dir", tmp_path, *args], tmp_path)
    got = brewster.render_script(scene, width=96, height=72, stereo="separate", depth_maps=True)
    files = sorted(tmp_path.glob("*.png"))
    assert sorted(got) == sorted(f.stem for f in files)
    assert {"hybrid_left", "hybrid_right", "hybrid_left_depth", "hybrid_right_depth"} <= set(got)
    for f in files:
        assert_same_picture(got[f.stem], read_png(f), f.stem)
    assert got["hybrid_left_depth"].dtype == np.uint16 and got["hybrid_left_depth"].ndim == 2
    assert np.any(got["hybrid_left"] != got["hybrid_right"]), "the two eyes see differently"


def test_a_frame_range_selects_frames_as_on_the_command_line():
    got = brewster.render_script(SCENES / "orbit.rhai", frames="3..4", width=48, height=48)
    assert sorted(got) == ["orbit-03", "orbit-04"]
    one = brewster.render_script(SCENES / "orbit.rhai", frames=4, width=48, height=48)
    assert list(one) == ["orbit-04"]
    assert_same_picture(one["orbit-04"], got["orbit-04"], "frame 4 alone and in a range")


def test_a_bad_script_raises_the_cli_message_with_its_place(tmp_path):
    bad = tmp_path / "bad.rhai"
    bad.write_text('material("skin", #{ color: [1, 0.8, 0.7] });\nsphere([0, 0, 0], 10, "bone");\nrender("x");\n')
    r = run_cli(["render", bad], tmp_path)
    assert r.returncode != 0
    line = r.stderr.strip().splitlines()[-1]
    assert line.startswith("brewster: error: ")
    with pytest.raises(brewster.ScriptError) as e:
        brewster.render_script(bad)
    assert str(e.value) == line[len("brewster: error: "):]
    assert e.value.file == str(bad) and e.value.line == 2 and e.value.column is not None
    assert "unknown material 'bone'" in str(e.value)


def test_a_syntax_error_names_line_and_column(tmp_path):
    bad = tmp_path / "syntax.rhai"
    bad.write_text('let a = 1;\nlet b = (2 + ;\n')
    r = run_cli(["render", bad], tmp_path)
    with pytest.raises(brewster.ScriptError) as e:
        brewster.render_script(bad)
    assert str(e.value) == r.stderr.strip().splitlines()[-1][len("brewster: error: "):]
    assert e.value.line == 2


def test_bad_options_and_missing_files_raise_clear_errors(tmp_path):
    with pytest.raises(brewster.BrewsterError, match="width"):
        brewster.render_script(SCENES / "hybrid.rhai", width="wide")
    with pytest.raises(brewster.BrewsterError, match="no-such-option|no_such_option"):
        brewster.render_script(SCENES / "hybrid.rhai", no_such_option=3)
    missing = tmp_path / "missing.rhai"
    r = run_cli(["render", missing], tmp_path)
    with pytest.raises(brewster.BrewsterError) as e:
        brewster.render_script(missing)
    assert str(e.value) == r.stderr.strip().splitlines()[-1][len("brewster: error: "):]
    assert str(missing) in str(e.value)
