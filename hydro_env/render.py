"""rgb_array frames: the surface and the rams, the loads, the fatigue-budget gauge."""
from __future__ import annotations

import numpy as np

from .plant import layout as L


def render_frame(batch, i: int, info: dict) -> np.ndarray:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    row = batch.out[i, -1]
    fig, axes = plt.subplots(1, 3, figsize=(6.4, 2.4), dpi=80)
    ax = axes[0]
    th = np.radians(row[L.SIG_SURFACE_DEG]) * 10.0  # x10 for visibility
    ax.plot([0, np.cos(th)], [0, -np.sin(th)], lw=4, color="C0")
    for lane, y in ((0, 0.25), (1, -0.25)):
        xp = row[L.SIG_RAM + lane]
        ax.barh(y - 0.6, xp, height=0.15, color="C1" if info.get(f"passivated_{lane + 1}", False) else "C2")
    ax.set_xlim(-1.2, 1.2)
    ax.set_ylim(-1.2, 1.0)
    ax.set_title(f"surface {row[L.SIG_SURFACE_DEG]:+.2f} deg (x10)", fontsize=8)
    ax.axis("off")
    ax = axes[1]
    loads = [row[L.SIG_LOAD], row[L.SIG_LOAD + 1]]
    ax.bar([1, 2], loads, color=["C3", "C4"])
    ax.set_ylim(-6000, 6000)
    ax.set_xticks([1, 2], ["Fr1", "Fr2"])
    ax.set_title("loads (lbf)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax = axes[2]
    used = float(info.get("budget_used", 0.0))
    ax.bar([0], [min(used, 1.0)], color="C3" if used >= 1 else "C1")
    ax.set_ylim(0, 1)
    ax.set_xticks([])
    ax.set_title(f"budget used {used:.2f}", fontsize=8)
    ax.tick_params(labelsize=7)
    fig.suptitle(f"t = {info.get('time_s', 0.0):.2f} s", fontsize=8)
    fig.tight_layout()
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
    plt.close(fig)
    return img
