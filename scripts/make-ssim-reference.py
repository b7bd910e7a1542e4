#!/usr/bin/env python3
"""Stores grey image pairs under crates/metrics/tests/data/ssim (16-bit PNGs made from
golden images' luminance, and a noisy and a blurred twin) with scikit-image's SSIM of
each pair (Gaussian window, sigma 1.5, data range 1, population covariance: Wang et al.'s
parameters, as brewster-metrics computes it) in expected.json.

pip install scikit-image pillow numpy; the files are small and committed.
"""
import json
import os

import numpy as np
from PIL import Image
from skimage.filters import gaussian
from skimage.metrics import structural_similarity

ROOT = os.path.join(os.path.dirname(__file__), "..")
OUT = os.path.join(ROOT, "crates/metrics/tests/data/ssim")
GOLDEN = os.path.join(ROOT, "tests/golden")


def grey(name):
    a = np.asarray(Image.open(os.path.join(GOLDEN, name))).astype(np.float64)
    a = a / (65535.0 if a.max() > 255 else 255.0)
    return np.round((0.2126 * a[..., 0] + 0.7152 * a[..., 1] + 0.0722 * a[..., 2]) * 65535) / 65535


def save(name, img):
    Image.fromarray(np.round(img * 65535).astype(np.uint16)).save(os.path.join(OUT, name))


def ssim(a, b):
    return float(structural_similarity(
        a, b, data_range=1.0, gaussian_weights=True, sigma=1.5, use_sample_covariance=False
    ))


os.makedirs(OUT, exist_ok=True)
rng = np.random.default_rng(3)
demo = grey("demo.png")
pairs = {
    "demo-vs-nearest": (demo, grey("demo-nearest.png")),
    "demo-vs-shadows-off": (demo, grey("demo-shadows-off.png")),
    "demo-vs-step-1.5": (demo, grey("demo-step-1.5.png")),
    "demo-vs-noise": (demo, np.clip(demo + rng.normal(0, 0.05, demo.shape), 0, 1)),
    "demo-vs-blur": (demo, gaussian(demo, sigma=1.2)),
}
expected = {}
for name, (a, b) in pairs.items():
    # Quantise as stored, so both sides compare the same numbers.
    a, b = (np.round(x * 65535) / 65535 for x in (a, b))
    save(f"{name}-a.png", a)
    save(f"{name}-b.png", b)
    expected[name] = ssim(a, b)
with open(os.path.join(OUT, "expected.json"), "w") as f:
    json.dump(expected, f, indent=1)
    f.write("\n")
print(expected)
