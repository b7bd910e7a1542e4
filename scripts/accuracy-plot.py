"""Plot accuracy.json (from the `accuracy` binary): error versus time per scene, one point
per setting, coloured by knob, the Pareto front joined. Usage: accuracy-plot.py JSON PNG"""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

rows = json.load(open(sys.argv[1]))
scenes = list(dict.fromkeys(r["scene"] for r in rows))
knobs = list(dict.fromkeys(r["knob"] for r in rows))
colours = plt.cm.tab10.colors
fig, axes = plt.subplots(1, len(scenes), figsize=(5.2 * len(scenes), 4.6), squeeze=False)
for ax, scene in zip(axes[0], scenes):
    rs = [r for r in rows if r["scene"] == scene]
    for k, knob in enumerate(knobs):
        pts = [r for r in rs if r["knob"] == knob]
        if pts:
            ax.scatter([r["median_s"] for r in pts], [r["rmse"] for r in pts],
                       color=colours[k % 10], label=knob, s=28, zorder=3)
    front = sorted(
        (r for r in rs
         if not any(o["median_s"] <= r["median_s"] and o["rmse"] <= r["rmse"]
                    and (o["median_s"] < r["median_s"] or o["rmse"] < r["rmse"]) for o in rs)),
        key=lambda r: r["median_s"])
    ax.plot([r["median_s"] for r in front], [r["rmse"] for r in front], "k--", lw=1, zorder=2)
    for r in front:
        ax.annotate(r["setting"], (r["median_s"], r["rmse"]), fontsize=6,
                    xytext=(4, 3), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("median time per frame (s)")
    ax.set_ylabel("RMSE against the converged reference")
    ax.set_title(scene)
    ax.grid(True, which="both", lw=0.3)
axes[0][0].legend(fontsize=7, loc="best")
fig.tight_layout()
fig.savefig(sys.argv[2], dpi=110, format="png")
