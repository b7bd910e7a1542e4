"""Shared helpers: the repository, the `brewster` binary the package is compared with,
and PNG files read by an independent decoder (pypng: 8- and 16-bit, RGB and grey)."""

import os
import pathlib
import subprocess

import numpy as np
import png
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]
DATA = ROOT / "data"


def brewster_binary() -> pathlib.Path:
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    exe = target / "release" / "brewster"
    if not exe.exists():
        pytest.fail(f"{exe} is missing: build it with `cargo build --release` first")
    return exe


def read_png(path) -> np.ndarray:
    """A PNG as an (H, W, C) array (or (H, W) for grey), uint8 or uint16."""
    width, height, rows, info = png.Reader(filename=str(path)).asDirect()
    dtype = np.uint16 if info["bitdepth"] > 8 else np.uint8
    a = np.vstack([np.asarray(r, dtype=dtype) for r in rows])
    planes = info["planes"]
    return a.reshape(height, width) if planes == 1 else a.reshape(height, width, planes)


def run_cli(args, cwd) -> subprocess.CompletedProcess:
    """`brewster ARGS` in `cwd`; the result with its stderr."""
    return subprocess.run(
        [str(brewster_binary()), *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
    )


def cli_render(args, cwd) -> None:
    r = run_cli(["render", *args], cwd)
    assert r.returncode == 0, r.stderr


def need(path: pathlib.Path) -> pathlib.Path:
    if not path.exists():
        pytest.fail(f"{path} is missing: run scripts/fetch-sample-data.sh")
    return path


def assert_same_picture(a: np.ndarray, b: np.ndarray, what: str) -> None:
    assert a.dtype == b.dtype and a.shape == b.shape, (
        f"{what}: {a.dtype}{a.shape} against {b.dtype}{b.shape}"
    )
    differ = np.argwhere(np.any(a != b, axis=-1) if a.ndim == 3 else a != b)
    assert differ.size == 0, f"{what}: {len(differ)} pixels differ, first at {differ[0]}"
