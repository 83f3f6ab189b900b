"""Rerunnable threshold tuning of the built-in monitors on public ``dev`` scenarios (never "test").

Two entry points:

``python -m evaluate.benchmark.tuning [n_scenarios] [jobs]`` (defaults 24 and 2: ~2-4 min on 2
cores). For each monitor and each value of its swept threshold it flies the first ``n`` dev
scenarios with the keep reference (evaluate.benchmark.flights) and prints their leaderboard row
(evaluate.benchmark.scoring): false, early and wrong-lane passivations, damaging OMFs caught, all
OMFs detected, flights whose budget was spent, the median latency in OMF periods.

``python -m evaluate.benchmark.tuning fusion [n_scenarios] [jobs]`` (defaults 400 and 2: ~4 min
of recording on 2 cores, then seconds per setting) tunes ``fusion`` by *replay*: every dev flight
is flown once with the "keep" reference (never passivate) and its observations recorded; a monitor
replayed on them sees exactly what it would see in its own flight up to its first passivation,
because the plant and its noise are deterministic and identical until an action differs. The replay
reports, per setting, false passivations, early and wrong-lane passivations, damaging OMFs caught
(passivated on the right lane while the keep flight's budget used was still < 1), all OMFs detected
and the median latency in OMF periods. It first prints the margins the defaults were chosen from:
the largest value of each detection statistic on the healthy flights and the smallest fight
amplitude of the damaging OMFs before their budget is spent. Rule used for the defaults: each limit
about twice the largest healthy value (the stall limit 1.6 times: it must stay below the ~5600 lbf
full force fight), then checked by the sweep (no false passivation, every damaging OMF caught).
``n`` = 400 takes the benchmark's 200 dev flights and the next 200 seeds of the same public suite
name. Confirm a choice with the real benchmark,
``python -m evaluate benchmark --suite dev --monitors fusion --jobs 2``.
"""
from __future__ import annotations

import inspect
import math
import sys
import time
from multiprocessing import Pool, get_context

import numpy as np

from hydro_env.env import ElevatorOMFEnv
from hydro_env.outcome import flight_outcome
from hydro_env.scenarios import Scenario, ScenarioGenerator
from monitors import BUILTIN
from monitors.base import DELTA_P, frames
from monitors.fusion import FusionMonitor

from .flights import damaging_seeds, fly_scenarios
from .scoring import leaderboard_row
from .suites import suite_scenarios

SWEEPS = {
    "residual": ("threshold_in", (0.05, 0.1, 0.15)),
    "band_amplitude": ("limits_in", ((0.03, 0.01), (0.05, 0.01), (0.08, 0.02))),
    "force_fight": ("threshold_lbf", (1500.0, 2000.0, 3000.0)),
    "spectral": ("pressure_threshold_psi", (400.0, 600.0, 900.0)),
    "fusion": ("fight_threshold_lbf", (1500.0, 2000.0, 2500.0)),
}

# the replayed sweep of ``fusion`` (``python -m evaluate.benchmark.tuning fusion``): one parameter at a time
FUSION_SWEEPS = {
    "fight_threshold_lbf": (1500.0, 2000.0, 2500.0, 3000.0),
    "stall_threshold_lbf": (0.0, 3000.0, 4000.0, 5000.0),
    "vote_threshold": (0.8, 1.0, 1.2, 1.5, 2.0),
    "isolation_margin": (0.1, 0.3, 0.6),
    "weights": ((1.0, 1.0, 1.0), (1.0, 1.0, 2.0), (0.5, 0.5, 2.0), (0.0, 0.0, 1.0)),
}


def _sweep_point(args):
    name, kwargs, scen_dicts, damaging = args
    mon = BUILTIN[name](**kwargs)
    return fly_scenarios({name: mon}, (Scenario.from_dict(d) for d in scen_dicts), damaging_seeds=damaging)


def main(n: int = 24, jobs: int = 2, sweeps=None) -> dict:
    scenarios = suite_scenarios("dev", n)
    n_omf = sum(s.omf is not None for s in scenarios)
    print(f"dev suite: {n} flights, {n_omf} with an OMF")
    t0 = time.time()
    damaging = damaging_seeds(scenarios, jobs=jobs)
    chunks = [[s.to_dict() for s in scenarios[j::jobs]] for j in range(jobs)]
    out = {}
    with Pool(jobs) as pool:
        for name, (param, values) in (sweeps or SWEEPS).items():
            for v in values:
                parts = pool.map(_sweep_point, [(name, {param: v}, c, damaging) for c in chunks if c])
                row = leaderboard_row(o for part in parts for o in part)
                out[(name, param, v)] = row
                print(f"{name:15s} {param}={v!s:14s} false={row['false_passivations']:2d} "
                      f"early={row['early_passivations']:2d} wrong={row['wrong_lane']:2d} "
                      f"caught={row['damaging_detected']}/{row['damaging_total']} "
                      f"det={row['omf_detected']:2d}/{n_omf} latency={row['latency_periods_median']:.2f} periods "
                      f"({time.time() - t0:.0f} s)", flush=True)
    return out


# ------------------------------------------------------------------ replay of recorded keep flights
def record_flight(scenario) -> dict:
    """Fly ``scenario`` with "keep" and record every observation, the budget used and the time."""
    env = ElevatorOMFEnv()
    obs, info = env.reset(options={"scenario": scenario})
    o, b, t = [obs], [info["budget_used"]], [info["time_s"]]
    while True:
        obs, _r, term, trunc, info = env.step(0)
        o.append(obs)
        b.append(info["budget_used"])
        t.append(info["time_s"])
        if term or trunc:
            break
    return {"seed": scenario.seed, "omf": scenario.omf,
            "obs": np.asarray(o, np.float32), "budget": np.asarray(b), "t": np.asarray(t)}


def record(n: int = 400, jobs: int = 2, suite: str = "dev") -> list[dict]:
    """Keep-flight recordings of ``ScenarioGenerator().suite(suite, n)`` (``suite`` "test" refused)."""
    if suite == "test":
        raise ValueError("never tune on the test suite")
    scenarios = ScenarioGenerator().suite(suite, n)
    if jobs > 1:
        with Pool(jobs) as pool:
            return pool.map(record_flight, scenarios, chunksize=4)
    return [record_flight(s) for s in scenarios]


def replay_outcome(monitor, rec: dict) -> dict:
    """The monitor on a recorded keep flight, up to its first passivation (exact until then): its
    outcome record (hydro_env.outcome), the budget used being the keep flight's at that passivation
    (at its end if none), labelled ``damaging`` from the keep flight."""
    monitor.reset(rec["seed"])
    k, a = None, 0
    for i, obs in enumerate(rec["obs"]):
        a = int(monitor.act(obs))
        if a:
            k = i
            break
    omf, t, b = rec["omf"], rec["t"], rec["budget"]
    passivated_at = tuple(float(t[k]) if a == lane else None for lane in (1, 2))
    healthy = omf is None
    out = flight_outcome(rec["seed"], None if healthy else omf.kind, 0 if healthy else omf.lane,
                         math.inf if healthy else omf.onset_s, 0.0 if healthy else omf.frequency_hz,
                         0.0 if healthy else omf.amplitude, passivated_at, float(b[-1] if k is None else b[k]),
                         float(t[-1]))
    out["damaging"] = bool(not healthy and b[-1] >= 1.0)
    return out


_RECORDS: list[dict] = []


def _replay_chunk(args):
    name, kwargs, idx = args
    mon = BUILTIN[name](**kwargs)
    return [replay_outcome(mon, _RECORDS[i]) for i in idx]


def replay(name: str, kwargs: dict, records: list[dict], jobs: int = 2) -> dict:
    """Replay the built-in monitor ``name(**kwargs)`` on ``records``: the leaderboard row of its
    outcomes (evaluate.benchmark.scoring), with the records under ``outcomes``."""
    global _RECORDS
    _RECORDS = records
    idx = list(range(len(records)))
    chunks = [(name, kwargs, idx[j::jobs]) for j in range(jobs)]
    if jobs > 1:
        with get_context("fork").Pool(jobs) as pool:  # the workers inherit the recordings
            res = [r for part in pool.map(_replay_chunk, chunks) for r in part]
    else:
        res = _replay_chunk(chunks[0])
    return {**leaderboard_row(res), "outcomes": res}


def fusion_statistics(rec: dict, **kwargs) -> dict:
    """Detection statistics of ``fusion`` along a recorded flight: the largest fight amplitude, the
    largest raw |F_ff| held for ``stall_persist_s`` and the largest |vote| held for ``vote_persist_s``
    (after 0.3 s on a healthy flight; after the onset and before the budget is spent, less 0.15 s,
    on an OMF flight)."""
    kw = dict(kwargs, fight_threshold_lbf=np.inf, vote_threshold=np.inf, stall_threshold_lbf=0.0,
              residual_crossings=0)
    mon = FusionMonitor(**kw)
    mon.reset(rec["seed"])
    t, omf = rec["t"], rec["omf"]
    end = t[-1] + 1.0
    if omf is not None and rec["budget"][-1] >= 1.0:
        end = t[int(np.argmax(rec["budget"] >= 1.0))] - 0.15
    start = 0.3 if omf is None else omf.onset_s
    amp, votes, ff = 0.0, [], []
    for i, obs in enumerate(rec["obs"]):
        mon.act(obs)
        if start <= t[i] < end:
            amp = max(amp, float(np.sqrt(2 * mon.fight.ms)))
            votes.append(abs(mon.score()[0]))
            dp = frames(obs)[:, list(DELTA_P)]
            ff.append(np.abs(0.5 * mon.ap * (dp[:, 0] - dp[:, 1])))
    return {"fight_amplitude_lbf": amp, "vote_held": _held(np.asarray(votes), mon.vote_persist / 10),
            "stall_held_lbf": _held(np.concatenate(ff) if ff else np.zeros(0), mon.stall_persist)}


def _held(x: np.ndarray, k: float) -> float:
    """The largest value ``x`` stays above for ``k`` consecutive samples."""
    k = max(1, int(round(k)))
    if len(x) < k:
        return 0.0
    return float(np.lib.stride_tricks.sliding_window_view(x, k).min(axis=1).max())


def tune_fusion(n: int = 400, jobs: int = 2, sweeps=None) -> dict:
    t0 = time.time()
    records = record(n, jobs)
    healthy = [r for r in records if r["omf"] is None]
    damaging = [r for r in records if r["omf"] is not None and r["budget"][-1] >= 1.0]
    print(f"dev suite: {n} flights recorded ({len(healthy)} healthy, {len(records) - len(healthy)} OMF, "
          f"{len(damaging)} damaging) in {time.time() - t0:.0f} s", flush=True)
    hs = [fusion_statistics(r) for r in healthy]
    ds = [(fusion_statistics(r)["fight_amplitude_lbf"], r["omf"].kind) for r in damaging]
    top = sorted(h["fight_amplitude_lbf"] for h in hs)[::-1][:3]
    vtop = sorted(h["vote_held"] for h in hs)[::-1][:3]
    stop = sorted(h["stall_held_lbf"] for h in hs)[::-1][:3]
    print(f"healthy flights: largest fight amplitude {', '.join(f'{x:.0f}' for x in top)} lbf; largest raw "
          f"|F_ff| held 0.1 s {', '.join(f'{x:.0f}' for x in stop)} lbf; largest |vote| held 0.3 s "
          f"{', '.join(f'{x:.2f}' for x in vtop)}")
    low = sorted(ds)[:5]
    print("damaging OMFs, smallest fight amplitude before the budget is spent: "
          + ", ".join(f"{a:.0f} lbf ({k})" for a, k in low))
    out = {"healthy_fight_max": top[0] if top else float("nan"), "healthy_vote_max": vtop[0] if vtop else float("nan"),
           "healthy_stall_max": stop[0] if stop else float("nan"),
           "damaging_fight_min": low[0][0] if low else float("nan")}
    defaults = {k: p.default for k, p in inspect.signature(FusionMonitor).parameters.items()}
    for param, values in (sweeps or FUSION_SWEEPS).items():
        for v in values:
            s = replay("fusion", {param: v}, records, jobs)
            mark = "*" if (np.allclose(v, defaults[param]) if np.ndim(v) else v == defaults[param]) else " "
            print(f"fusion {param}={v!s:18s}{mark} false={s['false_passivations']} early={s['early_passivations']} "
                  f"wrong={s['wrong_lane']} caught={s['damaging_detected']}/{s['damaging_total']} "
                  f"detected={s['omf_detected']}/{s['omf_total']} "
                  f"latency={s['latency_periods_median']:.2f} periods", flush=True)
            out[(param, v)] = {k: x for k, x in s.items() if k != "outcomes"}
    print(f"({time.time() - t0:.0f} s; * = default)")
    return out


if __name__ == "__main__":
    args = sys.argv[1:]
    if args and args[0] == "fusion":
        tune_fusion(*(int(a) for a in args[1:3]))
    else:
        main(*(int(a) for a in args[:2]))
