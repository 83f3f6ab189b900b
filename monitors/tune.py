"""Rerunnable threshold sweep of the built-in monitors on public ``dev`` scenarios (never "test").

``PYTHONPATH=. python -m monitors.tune [n_scenarios] [jobs]`` (defaults 24 and 2: ~2-4 min on 2
cores). For each monitor and each value of its swept threshold it flies
``ScenarioGenerator().suite("dev", n)`` and prints, over the flights:

* ``false``: flights with a false passivation (a lane passivated on a healthy flight, before the
  onset, or the wrong lane);
* ``det``: OMF flights where the failed lane was passivated (correct isolation);
* ``spent``: flights whose fatigue budget was spent (budget_used >= 1);
* ``late``: median detection delay after the onset (s).
"""
from __future__ import annotations

import sys
import time
from multiprocessing import Pool

import numpy as np

SWEEPS = {
    "residual": ("threshold_in", (0.05, 0.1, 0.15)),
    "band_amplitude": ("limits_in", ((0.03, 0.01), (0.05, 0.01), (0.08, 0.02))),
    "force_fight": ("threshold_lbf", (1500.0, 2000.0, 3000.0)),
    "spectral": ("pressure_threshold_psi", (400.0, 600.0, 900.0)),
}


def fly(args):
    name, kwargs, scenario = args
    from hydro_env.env import ElevatorOMFEnv
    import monitors
    mon = monitors.BUILTIN[name](**kwargs)
    env = ElevatorOMFEnv()
    obs, info = env.reset(options={"scenario": scenario})
    mon.reset(scenario.seed)
    while True:
        obs, r, term, trunc, info = env.step(mon.act(obs))
        if term or trunc:
            break
    passivated = any(info["lanes_passivated"])
    omf = scenario.omf is not None
    false = passivated and not info["correct_isolation"]
    det = omf and bool(info["correct_isolation"])
    delay = (info["detection_time_s"] - info["omf_onset_s"]) if det and info["detection_time_s"] is not None else np.nan
    return false, det, info["budget_used"] >= 1.0, delay, omf


def main(n: int = 24, jobs: int = 2, sweeps=None) -> dict:
    from hydro_env.scenarios import ScenarioGenerator
    scenarios = ScenarioGenerator().suite("dev", n)
    n_omf = sum(s.omf is not None for s in scenarios)
    print(f"dev suite: {n} flights, {n_omf} with an OMF")
    out = {}
    t0 = time.time()
    with Pool(jobs) as pool:
        for name, (param, values) in (sweeps or SWEEPS).items():
            for v in values:
                res = pool.map(fly, [(name, {param: v}, s) for s in scenarios])
                false = sum(r[0] for r in res)
                det = sum(r[1] for r in res)
                spent = sum(r[2] for r in res)
                delays = [r[3] for r in res if not np.isnan(r[3])]
                late = float(np.median(delays)) if delays else float("nan")
                out[(name, param, v)] = dict(false=false, det=det, omf=n_omf, spent=spent, late=late)
                print(f"{name:15s} {param}={v!s:14s} false={false:2d} det={det:2d}/{n_omf} spent={spent:2d} "
                      f"late={late:.2f}s  ({time.time() - t0:.0f} s)", flush=True)
    return out


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
