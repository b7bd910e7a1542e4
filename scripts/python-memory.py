#!/usr/bin/env python3
"""Peak memory and time of handing a large numpy array to Brewster, for docs/python.md.

Run with the package installed (scripts/python-tests.sh makes target/python-venv):

    target/python-venv/bin/python scripts/python-memory.py [--size 1024] [--render]

Makes an N³ uint8 array (1 GiB at the default 1024), then a brewster.Volume of it in
Fortran order (nibabel's) and in C order (numpy's default), reporting the resident
memory each adds at its peak (VmHWM, reset before each step) and the time it takes; with
--render, also a 256² render_volume of it and the process's peak.
"""

import argparse
import json
import time

import numpy as np

import brewster


def status(key):
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024
    raise KeyError(key)


def reset_peak():
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")


def step(what, fn):
    before = status("VmRSS")
    reset_peak()
    t = time.perf_counter()
    out = fn()
    seconds = time.perf_counter() - t
    peak = status("VmHWM")
    return out, {
        "step": what,
        "seconds": round(seconds, 3),
        "peak_growth_bytes": peak - before,
        "peak_rss_bytes": peak,
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--render", action="store_true")
    args = ap.parse_args()
    n = args.size
    report = []

    def make():
        a = np.zeros((n, n, n), np.uint8, order="F")
        r = np.hypot(*np.mgrid[0:n, 0:n].astype(np.float32) - n / 2)
        for k in range(n):  # a ball, slice by slice (no full-size temporaries)
            a[:, :, k] = np.where(np.hypot(r, k - n / 2) < 0.4 * n, 200, 10)
        return a

    a, r = step("array (Fortran order)", make)
    report.append(r)
    v, r = step("Volume(array), Fortran order", lambda: brewster.Volume(a))
    report.append(r)
    del v
    c = np.ascontiguousarray(a)
    del a
    v, r = step("Volume(array), C order (transposed)", lambda: brewster.Volume(c))
    report.append(r)
    del c
    if args.render:
        _, r = step(
            "render_volume(Volume), 256²",
            lambda: brewster.render_volume(v, width=256, height=256),
        )
        report.append(r)
    print(json.dumps({"array_bytes": n**3, "steps": report}, indent=1))


if __name__ == "__main__":
    main()
