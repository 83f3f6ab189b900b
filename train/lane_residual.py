"""``python -m train.lane_residual --suite S [--window-s 0.5] [--data DIR] [--json FILE]``: how well
each lane's valve-model velocity residual tells the failed lane from the healthy one, flight by
flight, on a suite's keep-flights.

The check behind the ``valve_residual`` channel set (docs/learned_monitors.md, "The valve-residual
round"). For every OMF flight it takes each lane's residual
(``monitors.residual.valve_velocity_residual_in_s``) over the ``window_s`` seconds after the onset,
takes its mean off and reports the RMS of each, and their ratio, failed lane over healthy lane. A
ratio above 1 means the residual alone points at the right lane. Analysis of an input, it tunes
nothing; run it on the tuning suites (``dev``, ``stress_dev``, ``wide_dev``) to design with, and
report a held-out suite only once a choice is made.
"""
from __future__ import annotations

import sys

import numpy as np

from monitors.base import CURRENT, DELTA_P, LVDT
from monitors.residual import valve_velocity_residual_in_s

from . import detector as D
from .cases import check_suite, suite_analysis_main, suite_keep_flights


def check_window_s(window_s) -> float:
    if isinstance(window_s, bool) or not (isinstance(window_s, (int, float)) and 0.01 <= window_s <= 60.0):
        raise ValueError(f"--window-s must be a number in [0.01, 60] (seconds), got {window_s!r}")
    return float(window_s)


def lane_ratios(fl: D.Flights, window_s: float = 0.5, family: list[str] | None = None) -> list[dict]:
    """Per OMF flight of ``fl``: the failed and the healthy lane's residual RMS (in/s, mean removed)
    over ``window_s`` seconds from the onset (to the flight's last frame), and their ratio;
    ``family``: each flight's family (default: the recorded one)."""
    window_s = check_window_s(window_s)
    rows = []
    for f in np.flatnonzero(fl.lane > 0):
        j0 = int(round(fl.onset_s[f] / D.FRAME_S))
        j1 = min(j0 + int(round(window_s / D.FRAME_S)), int(fl.n_frames[f]))
        if j1 - j0 < 3:  # the onset at the flight's end: nothing to see
            continue
        w = fl.frames[f, :j1]  # the whole history up to the window's end: the residual's delay has its frames
        rms = []
        for k in (0, 1):
            r = valve_velocity_residual_in_s(w[:, LVDT[k]], w[:, CURRENT[k]], w[:, DELTA_P[k]])[j0:j1]
            rms.append(float(np.sqrt(np.mean((r - r.mean()) ** 2))))
        failed, healthy = rms[fl.lane[f] - 1], rms[2 - fl.lane[f]]
        rows.append({"seed": int(fl.seeds[f]), "family": str(fl.family[f] if family is None else family[f]), "kind": D.KIND_NAME[int(fl.kind[f])],
                     "lane": int(fl.lane[f]), "amplitude": float(fl.amplitude[f]),
                     "frequency_hz": float(fl.frequency_hz[f]), "onset_s": float(fl.onset_s[f]),
                     "damaging": bool(fl.damaging[f]), "failed_rms_in_s": failed, "healthy_rms_in_s": healthy,
                     "ratio": failed / max(healthy, 1e-12)})
    return rows


def summary(rows: list[dict]) -> dict:
    """Over the rows of :func:`lane_ratios`: how many flights, the smallest ratio, its quartiles, how
    many point at the wrong lane (ratio < 1) or only weakly (< 1.2), and the smallest ratio per kind."""
    r = np.array([x["ratio"] for x in rows])
    if r.size == 0:
        return {"omf_flights": 0}
    kinds = sorted({x["kind"] for x in rows})
    return {"omf_flights": int(r.size), "min_ratio": float(r.min()),
            "quartiles": [float(q) for q in np.quantile(r, [0.25, 0.5, 0.75])],
            "below_1": int((r < 1.0).sum()), "below_1.2": int((r < 1.2).sum()),
            "min_ratio_by_kind": {k: float(min(x["ratio"] for x in rows if x["kind"] == k)) for k in kinds}}


def run(suite: str, window_s: float = 0.5, data: str | None = None) -> dict:
    """The rows and summary of :func:`lane_ratios` on ``suite``'s keep-flights (cached in ``data`` as
    ``python -m train.cases`` caches them)."""
    check_suite(suite)
    window_s = check_window_s(window_s)  # every argument checked before any flight
    fl, family = suite_keep_flights(suite, data)
    rows = lane_ratios(fl, window_s, family)
    return {"suite": suite, "window_s": window_s, "summary": summary(rows), "flights": rows}


def main(argv: list[str] | None = None) -> int:
    return suite_analysis_main(
        argv, "python -m train.lane_residual", __doc__,
        lambda ap: ap.add_argument("--window-s", type=float, default=0.5, help="seconds after the onset (default 0.5)"),
        lambda a: run(a.suite, a.window_s, a.data), lambda out: [out["summary"]])


if __name__ == "__main__":
    sys.exit(main())
