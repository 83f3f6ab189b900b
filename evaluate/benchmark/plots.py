"""Figures of a benchmark's outcome records (``python -m evaluate benchmark --plots DIR``)."""
from __future__ import annotations

import os

import numpy as np


def benchmark_plots(outcomes: list[dict], outdir: str) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    os.makedirs(outdir, exist_ok=True)
    files = []
    mons = [m for m in dict.fromkeys(o["monitor"] for o in outcomes) if m != "keep"]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    for k, m in enumerate(mons):
        det = [o for o in outcomes if o["monitor"] == m and o["detected"] and o["kind"] != "spring_rupture"]
        a1.loglog([o["frequency_hz"] for o in det], [max(o["detection_time_s"] - o["onset_s"], 1e-3) * 1e3 for o in det],
                  "o", ms=3, label=m, color=f"C{k}")
        omf = [o for o in outcomes if o["monitor"] == m and o["kind"] not in (None, "spring_rupture")]
        a2.semilogx([o["frequency_hz"] for o in omf], [o["budget_used"] for o in omf], "o", ms=3, label=m, color=f"C{k}")
    keep = [o for o in outcomes if o["monitor"] == "keep" and o["kind"] not in (None, "spring_rupture")]
    a2.semilogx([o["frequency_hz"] for o in keep], [o["budget_used"] for o in keep], "x", ms=3, color="0.6",
                label="left alone")
    f = np.logspace(-1, 2, 50)
    a1.loglog(f, 3e3 / f, "k--", lw=1, label="3 periods")
    a1.set_xlabel("OMF frequency (Hz)")
    a1.set_ylabel("detection latency (ms)")
    a1.grid(alpha=0.3, which="both")
    a1.legend(fontsize=7)
    a2.axhline(1.0, color="k", ls="--", lw=1, label="allowable (budget)")
    a2.set_xlabel("OMF frequency (Hz)")
    a2.set_ylabel("fatigue budget used")
    a2.set_yscale("symlog", linthresh=1e-3)
    a2.set_ylim(0.0, 2.0)
    a2.grid(alpha=0.3, which="both")
    a2.legend(fontsize=7)
    fig.tight_layout()
    path = os.path.join(outdir, "latency_and_budget_vs_frequency.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    files.append(path)
    grid = [o for o in outcomes if o["kind"] is not None and o["monitor"] != "keep"]
    kinds = sorted({o["kind"] for o in grid if o["kind"] != "spring_rupture"})
    if grid and kinds:
        fig, axes = plt.subplots(len(mons), len(kinds), figsize=(3 * len(kinds), 2.4 * len(mons)), squeeze=False)
        for i, m in enumerate(mons):
            for j, kd in enumerate(kinds):
                ax = axes[i][j]
                pts = [o for o in grid if o["monitor"] == m and o["kind"] == kd]
                for o in pts:
                    ok = o["detected"] and not o["wrong_lane"]
                    dmg = o["damaging"]
                    ax.scatter(o["frequency_hz"], o["amplitude"], marker="o" if dmg else "s", s=18,
                               c="C2" if ok else ("C3" if dmg else "0.7"))
                ax.set_xscale("log")
                ax.set_yscale("log")
                ax.set_title(f"{m}: {kd}", fontsize=7)
                ax.tick_params(labelsize=6)
        fig.suptitle("detection map (green detected, red missed damaging, grey missed harmless; circles damaging)",
                     fontsize=8)
        fig.tight_layout()
        path = os.path.join(outdir, "detection_map.png")
        fig.savefig(path, dpi=90)
        plt.close(fig)
        files.append(path)
    return files
