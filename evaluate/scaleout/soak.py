"""Soak: many random flights at the edges of the scenario space, counting what goes wrong.

``python -m evaluate soak --n 10000 --out results/soak [--jobs 2] [--backend local|ray]``

Flight ``i`` (built from ``--seed`` and ``i`` alone, in the worker that flies it) draws a
tolerance scale uniform in [0, 4] (the generator's maximum), then a scenario of that scale whose
OMF, of any kind, has an amplitude log-uniform up to the kind's maximum
(hydro_env.scenarios.MAX_OMF_AMPLITUDE: 1000 mA electrical, 2 in LVDT) and a frequency
log-uniform in 0.1 .. 250 Hz; 10 % of the flights are healthy. The flight is flown by one actor,
in turn: ``random`` (each step passivates a random lane with a probability drawn per flight,
log-uniform in 1e-3 .. 0.3), ``keep`` and every built-in rule-based monitor.

Every step's observation and reward and the final plant state are checked finite. A flight
counts as ``nan`` (a non-finite value), ``diverged`` (PlantDivergedError, or an ``info`` that
says the plant diverged) or ``exception`` (anything else raised, by the env or the actor); the
target is 0 of each. Shards of ``--shard-size`` flights are written as ``OUT/shards/soak-NNNNNN.json``
as they finish (atomically); a rerun skips the shards present (resume after a kill);
``OUT/summary.json`` holds the counts, per actor and per OMF kind, and the failed flights.
"""
from __future__ import annotations

import hashlib
import math
import os
import sys
import time
import traceback

import numpy as np

import monitors
from hydro_env.checks import integer, number
from hydro_env.env import ElevatorOMFEnv
from hydro_env.scenarios import MAX_OMF_AMPLITUDE, MAX_OMF_FREQUENCY_HZ, OMF_KINDS, ScenarioGenerator
from hydro_env.simulate import PlantDivergedError
from monitors.registry import make_monitor

from ..outputs import atomic_write_json
from .backends import check_backend, get_backend


SOAK_VERSION = 1
MAX_TOLERANCE_SCALE = 4.0
HEALTHY_FRACTION = 0.1
RANDOM_ACT_PROBABILITY_RANGE = (1e-3, 0.3)  # per step, log-uniform per flight
MAX_SOAK_FLIGHTS = 10_000_000
SETTINGS = ("n_flights", "seed", "duration_s", "shard_size", "version")


def actors() -> list[str]:
    return ["random", "keep", *sorted(monitors.BUILTIN)]


def _seed(seed: int, *parts) -> int:
    key = "/".join(str(p) for p in (seed, "soak", *parts))
    return int.from_bytes(hashlib.sha256(key.encode()).digest()[:8], "big") >> 1


def flight(settings: dict, i: int):
    """(Scenario, actor name, tolerance scale, random-action probability) of soak flight ``i``."""
    rng = np.random.default_rng(_seed(settings["seed"], i))
    scale = float(rng.uniform(0.0, MAX_TOLERANCE_SCALE))
    lo = ScenarioGenerator().amplitude_ranges
    d = settings["duration_s"]
    gen = ScenarioGenerator(
        duration_s=d, healthy_fraction=HEALTHY_FRACTION, tolerance_scale=scale,
        # the default's segment and gust lengths (0.5..3 s, 0.1..1 s), fitted into short flights
        segment_duration_range_s=(min(0.5, 0.5 * d), min(3.0, d)), gust_duration_range_s=(min(0.1, 0.5 * d), min(1.0, d)),
        frequency_range_hz=(0.1, MAX_OMF_FREQUENCY_HZ),
        amplitude_ranges={k: (lo[k][0], MAX_OMF_AMPLITUDE[k]) for k in OMF_KINDS if k != "spring_rupture"})
    names = actors()
    p_lo, p_hi = RANDOM_ACT_PROBABILITY_RANGE
    p_act = float(10 ** rng.uniform(math.log10(p_lo), math.log10(p_hi)))
    return gen.sample(_seed(settings["seed"], i, "scenario")), names[i % len(names)], scale, p_act


class _RandomActor:
    name = "random"

    def __init__(self, p_act: float, seed: int):
        self.p_act, self.rng = p_act, np.random.default_rng(seed)

    def reset(self, seed=None):
        pass

    def act(self, obs):
        return int(self.rng.integers(1, 3)) if self.rng.random() < self.p_act else 0


def fly_one(settings: dict, i: int, env=None, monitors_by_name: dict | None = None) -> dict:
    """Fly soak flight ``i``; its record (never raises for a failure of the flight itself)."""
    t0 = time.process_time()
    sc, actor, scale, p_act = flight(settings, i)
    omf = sc.omf
    rec = {"flight": i, "seed": sc.seed, "actor": actor, "tolerance_scale": scale,
           "kind": None if omf is None else omf.kind, "lane": None if omf is None else int(omf.lane),
           "frequency_hz": None if omf is None else float(omf.frequency_hz),
           "amplitude": None if omf is None else float(omf.amplitude),
           "steps": 0, "flight_s": 0.0, "budget_used": None, "nan": False, "diverged": False, "exception": None,
           "detail": None}
    try:
        env = env or ElevatorOMFEnv()
        if actor == "random":
            mon = _RandomActor(p_act, _seed(settings["seed"], i, "actions"))
        else:
            cache = monitors_by_name if monitors_by_name is not None else {}
            mon = cache.get(actor) or cache.setdefault(actor, make_monitor(actor))
        obs, info = env.reset(options={"scenario": sc})
        mon.reset(sc.seed)
        while True:
            if not np.all(np.isfinite(obs)):
                rec["nan"], rec["detail"] = True, f"non-finite observation at step {rec['steps']}"
                break
            obs, r, term, trunc, info = env.step(int(mon.act(obs)))
            rec["steps"] += 1
            if info.get("diverged"):
                rec["diverged"], rec["detail"] = True, str(info.get("diverged_state") or info["diverged"])
                break
            if not math.isfinite(r):
                rec["nan"], rec["detail"] = True, f"non-finite reward {r!r} at step {rec['steps']}"
                break
            if term or trunc:
                break
        rec["flight_s"] = float(info.get("time_s", 0.0))
        budget = float(info.get("budget_used", math.nan))
        rec["budget_used"] = budget
        if not rec["nan"] and not rec["diverged"]:
            if not math.isfinite(budget):
                rec["nan"], rec["detail"] = True, f"non-finite budget_used {budget!r}"
            elif not np.all(np.isfinite(env.batch.x[0])):
                rec["nan"], rec["detail"] = True, "non-finite plant state at the end of the flight"
    except PlantDivergedError as exc:
        rec["diverged"], rec["detail"] = True, str(exc)[:300]
    except Exception as exc:  # noqa: BLE001 - counted, not raised: the soak is about finding these
        rec["exception"] = type(exc).__name__
        rec["detail"] = "".join(traceback.format_exception_only(type(exc), exc)).strip()[:300]
    rec["cpu_s"] = time.process_time() - t0
    return rec


def run_soak_shard(args) -> list[dict]:
    """Worker: the records of shard ``k``."""
    settings, k = args
    env, mons = ElevatorOMFEnv(), {}
    lo, hi = k * settings["shard_size"], min((k + 1) * settings["shard_size"], settings["n_flights"])
    out = []
    for i in range(lo, hi):
        rec = fly_one(settings, i, env, mons)
        if rec["exception"] or rec["diverged"] or rec["nan"]:
            env = ElevatorOMFEnv()  # never reuse an env a failure left in an unknown state
        out.append(rec)
    return out


def _shard_path(out_dir: str, k: int) -> str:
    return os.path.join(out_dir, "shards", f"soak-{k:06d}.json")


def make_settings(n_flights: int, seed: int = 0, duration_s: float = 10.0, shard_size: int = 50) -> dict:
    return {"n_flights": integer("soak n_flights (--n)", n_flights, 1, MAX_SOAK_FLIGHTS),
            "seed": integer("soak seed (--seed)", seed, 0, 2 ** 63 - 1),
            "duration_s": number("soak duration_s (--duration-s)", duration_s, 0.1, 3600.0),
            "shard_size": integer("soak shard_size (--shard-size)", shard_size, 1, 100_000),
            "version": SOAK_VERSION}


def summarise(records: list[dict], settings: dict) -> dict:
    def counts(rows):
        return {"flights": len(rows), "nan": sum(r["nan"] for r in rows),
                "diverged": sum(r["diverged"] for r in rows),
                "exception": sum(r["exception"] is not None for r in rows)}
    by_actor = {a: counts([r for r in records if r["actor"] == a]) for a in dict.fromkeys(r["actor"] for r in records)}
    kinds = dict.fromkeys("healthy" if r["kind"] is None else r["kind"] for r in records)
    by_kind = {k: counts([r for r in records if (r["kind"] or "healthy") == k]) for k in kinds}
    failed = [r for r in records if r["nan"] or r["diverged"] or r["exception"]]
    budgets = [r["budget_used"] for r in records if r["budget_used"] is not None and math.isfinite(r["budget_used"])]
    return {"settings": settings, **counts(records), "by_actor": by_actor, "by_kind": by_kind,
            "tolerance_scale_max": max(r["tolerance_scale"] for r in records),
            "amplitude_max": {k: max((r["amplitude"] for r in records if r["kind"] == k), default=None)
                              for k in kinds if k != "healthy"},
            "frequency_hz_max": max((r["frequency_hz"] for r in records if r["frequency_hz"] is not None),
                                    default=None),
            "simulated_s": sum(r["flight_s"] for r in records), "cpu_s": sum(r["cpu_s"] for r in records),
            "budget_used_max": max(budgets, default=None), "failed": failed[:50]}


def run_soak(out_dir: str, settings: dict, backend: str = "local", jobs: int | None = None,
             address: str | None = None, max_shards: int | None = None, progress: bool = False) -> dict:
    """Run or resume a soak into ``out_dir``; the summary once every shard exists."""
    import json
    check_backend(backend)
    os.makedirs(os.path.join(out_dir, "shards"), exist_ok=True)
    man_path = os.path.join(out_dir, "soak.json")
    if os.path.exists(man_path):
        with open(man_path) as fh:
            old = json.load(fh)
        if not isinstance(old, dict) or old.get("settings") != settings:
            raise ValueError(f"{out_dir} holds a soak with other settings ({old.get('settings') if isinstance(old, dict) else old}); "
                             f"this one is {settings}: choose another --out")
        man = old
    else:
        man = {"settings": settings, "runs": []}
    n_sh = -(-settings["n_flights"] // settings["shard_size"])
    todo = [k for k in range(n_sh) if not os.path.exists(_shard_path(out_dir, k))]
    if max_shards is not None:
        todo = todo[:max_shards]
    t0 = time.perf_counter()
    if todo:
        atomic_write_json(man_path, man)
        with get_backend(backend, jobs, address) as be:
            for j, (idx, recs) in enumerate(be.imap(run_soak_shard, [(settings, k) for k in todo])):
                atomic_write_json(_shard_path(out_dir, todo[idx]), recs, indent=None)
                if progress:
                    sys.stderr.write(f"\rsoak: {n_sh - len(todo) + j + 1}/{n_sh} shards, "
                                     f"{time.perf_counter() - t0:7.0f} s")
                    sys.stderr.flush()
        if progress:
            sys.stderr.write("\n")
        man["runs"].append({"shards": len(todo), "wall_s": round(time.perf_counter() - t0, 1), "backend": backend,
                            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(time.time() -
                                                                                             (time.perf_counter() - t0)))})
        atomic_write_json(man_path, man)
    missing = [k for k in range(n_sh) if not os.path.exists(_shard_path(out_dir, k))]
    out = {"out_dir": out_dir, "computed": len(todo), "missing": len(missing), "complete": not missing,
           "wall_s": time.perf_counter() - t0, "summary": None}
    if not missing:
        records = []
        for k in range(n_sh):
            with open(_shard_path(out_dir, k)) as fh:
                recs = json.load(fh)
            lo, hi = k * settings["shard_size"], min((k + 1) * settings["shard_size"], settings["n_flights"])
            if [r.get("flight") for r in recs] != list(range(lo, hi)):
                raise ValueError(f"{_shard_path(out_dir, k)} does not hold flights {lo}..{hi - 1}: delete it and "
                                 f"rerun to recompute it")
            records += recs
        summ = summarise(records, settings)
        summ["wall_s_runs"] = [r["wall_s"] for r in man["runs"]]
        atomic_write_json(os.path.join(out_dir, "summary.json"), summ)
        out["summary"] = summ
    return out


def main(n: int = 10_000, out_dir: str = "results/soak", seed: int = 0, duration_s: float = 10.0,
         shard_size: int = 50, backend: str = "local", jobs: int | None = None, address: str | None = None,
         max_shards: int | None = None) -> int:
    settings = make_settings(n, seed, duration_s, shard_size)
    print(f"soak: {settings['n_flights']} flights of {settings['duration_s']} s (seed {settings['seed']}), actors "
          f"{actors()} in turn, shards of {settings['shard_size']} -> {out_dir}")
    res = run_soak(out_dir, settings, backend, jobs, address, max_shards, progress=sys.stderr.isatty())
    if not res["complete"]:
        print(f"{res['computed']} shards computed in {res['wall_s']:.0f} s, {res['missing']} left: rerun to resume")
        return 0
    s = res["summary"]
    print(f"{s['flights']} flights: {s['nan']} NaN, {s['diverged']} diverged, {s['exception']} exceptions "
          f"(this run: {res['computed']} shards in {res['wall_s']:.0f} s; all runs: {sum(s['wall_s_runs']):.0f} s "
          f"wall, {s['cpu_s']:.0f} CPU-s, {s['simulated_s']:.0f} simulated s)")
    for r in s["failed"][:10]:
        print(f"  flight {r['flight']} ({r['actor']}, {r['kind']}): "
              f"{'nan' if r['nan'] else 'diverged' if r['diverged'] else r['exception']}: {r['detail']}")
    print(f"wrote {os.path.join(out_dir, 'summary.json')}")
    return 0 if not s["failed"] else 1
