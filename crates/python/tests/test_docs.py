"""The examples of docs/python.md run as written, in order, and give what they say."""

import os
import re

import numpy as np

import brewster
from conftest import DATA, ROOT, need


def test_the_documented_examples_run(monkeypatch):
    need(DATA / "mricron" / "ch2.nii.gz")
    monkeypatch.chdir(ROOT)
    text = (ROOT / "docs" / "python.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 4
    ns = {}
    for b in blocks:
        exec(compile(b, os.fspath(ROOT / "docs" / "python.md"), "exec"), ns)
    assert ns["left"].shape == (384, 384, 3) and ns["left"].dtype == np.uint8
    assert isinstance(ns["pic"], brewster.Image) and ns["pic"].shape == (384, 384, 3)
    assert [f.name for f in ns["turn"]] == ["turn-0", "turn-1", "turn-2", "turn-3"]
    for name in ("mip", "lit"):
        assert ns[name].array.max() > 100, f"{name} shows the head"
