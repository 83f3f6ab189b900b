"""Monitor / policy benchmark on fixed scenario suites (``python -m evaluate benchmark``).

Suites are fixed lists of seeded scenarios (hydro_env.scenarios), identical on every machine (their
hash is printed and stored). Every monitor flies every scenario in ``HydroOMF/ElevatorOMF-v0``;
a "keep" reference run (never passivate) tells which OMFs are damaging (they spend the exposure
budget if left alone). Metrics: docs/benchmark.md.
"""
from __future__ import annotations

import hashlib
import importlib
import math
import os
import sys
import time

import numpy as np

from hydro_env.checks import integer as _check_int
from hydro_env.scenarios import Scenario, ScenarioGenerator

SUITES = ("smoke", "dev", "test", "large", "stress_dev", "stress", "sweep")
SMOKE_GENERATOR = dict(duration_s=4.0, segment_duration_range_s=(0.3, 1.5))
MAX_SUITE_SCENARIOS = 1_000_000


# ------------------------------------------------------------------ suites
def suite_scenarios(name: str, n: int | None = None) -> list[Scenario]:
    """The fixed scenario list of a suite: smoke (12 short flights, CI), dev (public, 200), test
    (held-out seeds of the same generator, 200), large (1,000 more held-out seeds of it), stress_dev
    / stress (the envelope families of evaluate/stress.py, 850 / 1,700 flights; tune on stress_dev
    only), sweep (frequency x amplitude grid per OMF type). ``n`` (None: the suite's size) takes the
    first ``n`` of any suite but the sweep."""
    if n is not None:
        if name == "sweep":
            raise ValueError("n (--n) applies to the smoke, dev, test, large and stress suites; the sweep suite is "
                             "a fixed grid")
        n = _check_int("n (--n, number of scenarios)", n, 1, MAX_SUITE_SCENARIOS)
    if name in ("stress", "stress_dev"):
        from .stress import stress_scenarios
        out = stress_scenarios(name, 1.0 if name == "stress" else 0.5)
        return out[:n] if n else out
    if name == "large":
        return ScenarioGenerator().suite("large", n or 1000)
    if name == "smoke":
        return ScenarioGenerator(**SMOKE_GENERATOR).suite("smoke", n or 12)
    if name == "dev":
        return ScenarioGenerator().suite("dev", n or 200)
    if name == "test":
        return ScenarioGenerator().suite("test", n or 200)
    if name == "sweep":
        return sweep_scenarios()
    raise ValueError(f"unknown suite {name!r}; allowed: {list(SUITES)}")


SWEEP_FREQS_HZ = (0.3, 1.0, 3.0, 10.0, 30.0, 55.0, 80.0)
SWEEP_AMPLITUDES = {"electrical_solid": (100.0,), "electrical_liquid": (1.0, 4.0, 8.0),
                    "lvdt_solid": (0.01, 0.05, 0.2), "lvdt_liquid": (0.01, 0.05, 0.2)}
# small liquid currents (a failing valve, not damaging), appended after the spring rupture so that the
# rows above keep their seeds: the smallest liquid current a monitor detects
SWEEP_SMALL_LIQUID_MA = (0.1, 0.2, 0.3, 0.5)


def sweep_scenarios() -> list[Scenario]:
    """A frequency x amplitude grid per OMF type on lane 1 (onset 2 s, 10 s flights, command hold 0,
    default noise, no tolerances), plus one spring rupture: the thesis's sweep, for monitors."""
    out = []
    k = 0
    for kind, amps in SWEEP_AMPLITUDES.items():
        for amp in amps:
            for f in SWEEP_FREQS_HZ:
                out.append(Scenario.from_dict({"seed": 10_000 + k, "duration_s": 10.0, "omf": {
                    "kind": kind, "lane": 1, "onset_s": 2.0, "frequency_hz": f, "amplitude": amp,
                    "waveform": "square" if kind == "electrical_solid" else "sine", "phase_rad": 0.0}}))
                k += 1
    out.append(Scenario.from_dict({"seed": 10_000 + k, "duration_s": 10.0, "omf": {
        "kind": "spring_rupture", "lane": 1, "onset_s": 2.0, "frequency_hz": 1.0, "amplitude": 0.0,
        "waveform": "square", "phase_rad": 0.0}}))
    k += 1
    for amp in SWEEP_SMALL_LIQUID_MA:
        for f in SWEEP_FREQS_HZ:
            out.append(Scenario.from_dict({"seed": 10_000 + k, "duration_s": 10.0, "omf": {
                "kind": "electrical_liquid", "lane": 1, "onset_s": 2.0, "frequency_hz": f, "amplitude": amp,
                "waveform": "sine", "phase_rad": 0.0}}))
            k += 1
    return out


def suite_hash(scenarios: list[Scenario]) -> str:
    h = hashlib.sha256()
    for s in scenarios:
        h.update(s.to_json().encode())
    return h.hexdigest()[:16]


# ------------------------------------------------------------------ monitors by name
def builtin_monitors() -> dict:
    import monitors
    return dict(getattr(monitors, "BUILTIN", {}))


def monitor_class(spec: str):
    """The class behind a monitor spec: ``keep``, a built-in name or ``module:Class``."""
    if spec == "keep":
        from monitors.base import KeepMonitor
        return KeepMonitor
    if ":" in spec:
        mod, _, cls = spec.partition(":")
        try:
            return getattr(importlib.import_module(mod), cls)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"cannot load monitor {spec!r}: {exc}") from exc
    table = builtin_monitors()
    if spec not in table:
        raise ValueError(f"unknown monitor {spec!r}; built-in: {sorted(table)}, or give module:Class")
    return table[spec]


def check_monitor_spec(spec: str) -> str:
    """``spec`` if it is well formed, without importing any ``module:Class`` or loading any
    ``policy:FILE`` (a plan / dry run must not run foreign code): a built-in name, ``keep``, a
    ``module:Class`` of Python identifiers, or ``policy:FILE`` of an existing file or detector folder."""
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"a monitor spec must be a non-empty string, got {spec!r}")
    if spec == "keep":
        return spec
    if spec.startswith("policy:"):
        path = spec[len("policy:"):]
        from monitors.learned import is_detector  # a look at file names only: nothing is loaded
        if not (os.path.isfile(path) or is_detector(path)):
            raise ValueError(f"monitor {spec!r}: {path!r} does not exist as a policy file or a learned "
                             f"detector folder")
        return spec
    if ":" in spec:
        mod, _, cls = spec.partition(":")
        if not all(p.isidentifier() for p in mod.split(".")) or not cls.isidentifier():
            raise ValueError(f"monitor {spec!r}: module:Class needs a dotted module path and a class name")
        return spec
    table = builtin_monitors()
    if spec not in table:
        raise ValueError(f"unknown monitor {spec!r}; built-in: {sorted(table)}, or give module:Class")
    return spec


def make_monitor(spec: str):
    """A monitor from its built-in name, ``module:Class`` or ``policy:FILE`` (a saved SB3 policy)."""
    if spec.startswith("policy:"):
        from monitors.learned import LearnedMonitor, is_detector
        path = spec[len("policy:"):]
        if is_detector(path):  # a learned detector: JSON + npz, numpy only
            m = LearnedMonitor(path)
        else:
            from .policy import PolicyMonitor
            m = PolicyMonitor(path)
    else:
        m = monitor_class(spec)()
    for attr in ("name", "reset", "act"):
        if not hasattr(m, attr):
            raise ValueError(f"monitor {spec!r} has no {attr!r}: a monitor needs name, reset(seed) and act(obs)")
    return m


def monitor_specs(arg: str) -> list[str]:
    if arg == "all":
        return sorted(builtin_monitors())
    specs = [s.strip() for s in arg.split(",") if s.strip()]
    if not specs:
        raise ValueError("--monitors needs 'all', a name or module:Class (comma-separated)")
    return specs


# ------------------------------------------------------------------ flying
def fly(monitor, scenario: Scenario, env=None) -> dict:
    """One flight of ``scenario`` under ``monitor``; the outcome as a flat dict."""
    from hydro_env.env import ElevatorOMFEnv
    env = env or ElevatorOMFEnv()
    obs, info = env.reset(options={"scenario": scenario})
    monitor.reset(scenario.seed)
    while True:
        obs, _r, term, trunc, info = env.step(int(monitor.act(obs)))
        if term or trunc:
            break
    return outcome(scenario, env, info)


def fly_all(monitors: dict, scenario: Scenario, env=None) -> dict:
    """Every monitor of ``monitors`` (name -> monitor) on one scenario; outcomes by name, each equal
    to ``fly(monitor, scenario)``. The monitors share one flight while they all keep (until then
    every one of them sees the same observations); a monitor that acts forks the env at that step
    (``ElevatorOMFEnv.fork``) and flies on alone. Healthy flights that nobody trips cost one
    simulation instead of one per monitor."""
    from hydro_env.env import ElevatorOMFEnv
    env = env or ElevatorOMFEnv()
    obs, info = env.reset(options={"scenario": scenario})
    for m in monitors.values():
        m.reset(scenario.seed)
    riding = list(monitors)
    out = {}
    while riding:
        actions = {name: int(monitors[name].act(obs)) for name in riding}
        for name, a in actions.items():
            if a != 0:
                branch = env.fork()
                b_obs, _r, term, trunc, b_info = branch.step(a)
                while not (term or trunc):
                    b_obs, _r, term, trunc, b_info = branch.step(int(monitors[name].act(b_obs)))
                out[name] = outcome(scenario, branch, b_info)
        riding = [name for name in riding if actions[name] == 0]
        if not riding:
            break
        obs, _r, term, trunc, info = env.step(0)
        if term or trunc:
            for name in riding:
                out[name] = outcome(scenario, env, info)
            break
    return {name: out[name] for name in monitors}


def outcome(scenario: Scenario, env, info: dict) -> dict:
    """The flat outcome of a finished flight of ``scenario`` in ``env`` (its last ``info``)."""
    first_pass = [None if t < 0 else float(t) for t in env.batch.passivated_at[0]]  # latched command times
    omf = scenario.omf
    onset = None if omf is None else float(omf.onset_s)
    lane = None if omf is None else int(omf.lane)
    passivated = [p is not None for p in first_pass]
    if omf is None:
        detected = wrong = early = False
        false_pass = any(passivated)
    else:
        t_failed = first_pass[lane - 1]
        detected = t_failed is not None and t_failed >= onset
        early = t_failed is not None and t_failed < onset
        wrong = passivated[2 - lane]
        false_pass = False
    return {
        "seed": scenario.seed, "kind": None if omf is None else omf.kind, "lane": lane, "onset_s": onset,
        "frequency_hz": None if omf is None else float(omf.frequency_hz),
        "amplitude": None if omf is None else float(omf.amplitude),
        "flight_s": info["time_s"], "budget_used": float(info["budget_used"]),
        "passivated_1": passivated[0], "passivated_2": passivated[1],
        "detected": bool(detected), "detection_time_s": first_pass[lane - 1] if detected else None,
        "wrong_lane": bool(wrong), "false_passivation": bool(false_pass), "early_passivation": bool(early),
        "structure_spent": bool(info["budget_used"] >= 1.0),
    }


def _worker(args):
    specs, scen_dicts = args
    from hydro_env.env import ElevatorOMFEnv
    env = ElevatorOMFEnv()
    mons = {s: make_monitor(s) for s in specs}
    out = []
    for d in scen_dicts:
        sc = Scenario.from_dict(d)
        for s, r in fly_all(mons, sc, env).items():
            r["monitor"] = s
            out.append(r)
    return out


def run_suite(scenarios: list[Scenario], specs: list[str], jobs: int | None = None, progress: bool = True,
              backend: str = "local", address: str | None = None) -> list[dict]:
    """Every monitor (and the keep reference) on every scenario, across the cores (``backend``
    "local", a process pool of ``jobs``) or a Ray cluster (``backend`` "ray", ``address`` None for a
    local instance, "auto" or "ray://host:10001"; evaluate/backends.py). Outcomes come in scenario
    order, each scenario's in ``["keep", *specs]`` order, whatever the backend or the number of jobs."""
    from .backends import check_backend, get_backend
    check_backend(backend)
    specs = list(dict.fromkeys(["keep"] + [s for s in specs if s != "keep"]))
    for s in specs:  # fail fast, in this process, on a bad name
        make_monitor(s)
    t0 = time.perf_counter()
    with get_backend(backend, jobs, address) as be:
        jobs = be.workers if backend == "ray" else (jobs or os.cpu_count() or 1)
        k = max(1, 4 * jobs)
        chunks = [[sc.to_dict() for sc in scenarios[i::k]] for i in range(k)]
        chunks = [c for c in chunks if c]
        per_chunk = be.map(_worker, [(specs, c) for c in chunks],
                           progress=(lambda d, t: _bar(d, t, t0)) if progress else None)
    if progress:
        sys.stderr.write("\n")
    by_pos: list[list[dict]] = [[] for _ in scenarios]
    for i, rows in enumerate(per_chunk):  # chunk i holds scenarios i, i + k, i + 2k, ...
        for j in range(len(rows) // len(specs)):
            by_pos[i + j * k] = rows[j * len(specs):(j + 1) * len(specs)]
    results = [r for rows in by_pos for r in rows]
    keep = {r["seed"]: r for r in results if r["monitor"] == "keep"}
    for r in results:
        r["damaging"] = bool(r["kind"] is not None and keep[r["seed"]]["structure_spent"])
    return results


def _bar(done, total, t0):
    k = int(30 * done / total)
    sys.stderr.write(f"\rbenchmark [{'#' * k}{'.' * (30 - k)}] {done}/{total} {time.perf_counter() - t0:5.1f} s")
    sys.stderr.flush()


# ------------------------------------------------------------------ metrics
def _pct(values, q):
    return float(np.percentile(values, q)) if len(values) else math.nan


def wilson_interval(k: int, n: int, z: float = 1.959964) -> list:
    """Wilson score interval [lo, hi] of a proportion k / n (95 % by default); [nan, nan] for n = 0."""
    if n <= 0:
        return [math.nan, math.nan]
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return [0.0 if k == 0 else max(0.0, mid - half), 1.0 if k == n else min(1.0, mid + half)]


SMALL_LIQUID_MA = (0.5, 2.0)  # liquid current failures not damaging but a failing valve's sign


def metrics(outcomes: list[dict]) -> dict:
    """Leaderboard metrics of one monitor's outcomes (docs/benchmark.md); ``*_ci95`` are Wilson 95 %
    intervals of the rate beside them."""
    omf = [o for o in outcomes if o["kind"] is not None]
    healthy = [o for o in outcomes if o["kind"] is None]
    damaging = [o for o in omf if o["damaging"]]
    caught = [o for o in damaging if o["detected"] and not o["structure_spent"] and not o["wrong_lane"]]
    det = [o for o in omf if o["detected"]]
    lat_s = [o["detection_time_s"] - o["onset_s"] for o in det]
    # a spring rupture self-excites at its own frequency: no injected frequency to count periods of
    lat_periods = [(o["detection_time_s"] - o["onset_s"]) * o["frequency_hz"] for o in det
                   if o["kind"] != "spring_rupture"]
    hours = sum(o["flight_s"] for o in healthy) / 3600.0
    fp = sum(o["false_passivation"] for o in healthy)
    budget = [o["budget_used"] for o in omf]
    per_flight = []
    for o in outcomes:
        if o["kind"] is None:
            per_flight.append(0.0 if (o["passivated_1"] or o["passivated_2"]) else 1.0)
        elif o["wrong_lane"] or o["early_passivation"]:
            per_flight.append(0.0)
        else:
            per_flight.append(1.0 - min(o["budget_used"], 1.0))
    def isolated(o):
        return o["detected"] and not o["wrong_lane"]

    liquid = [o for o in omf if o["kind"] == "electrical_liquid"]
    small = [o for o in liquid if SMALL_LIQUID_MA[0] <= o["amplitude"] <= SMALL_LIQUID_MA[1]]
    small_ok = [o for o in small if isolated(o)]
    liquid_ok = [o["amplitude"] for o in liquid if isolated(o)]
    wrong = int(sum(o["wrong_lane"] for o in omf))
    return {
        "damaging_detected": len(caught), "damaging_total": len(damaging),
        "damaging_detected_ci95": wilson_interval(len(caught), len(damaging)),
        "false_passivation_ci95": wilson_interval(int(fp), len(healthy)),
        "wrong_lane_ci95": wilson_interval(wrong, len(omf)),
        "small_liquid_isolated": len(small_ok), "small_liquid_total": len(small),
        "small_liquid_isolated_ci95": wilson_interval(len(small_ok), len(small)),
        "liquid_min_detected_ma": float(min(liquid_ok)) if liquid_ok else math.nan,
        "omf_detected": len(det), "omf_total": len(omf),
        "false_passivations": int(fp), "healthy_flights": len(healthy),
        "false_passivations_per_flight_hour": fp / hours if hours > 0 else math.nan,
        "early_passivations": int(sum(o["early_passivation"] for o in omf)),
        "wrong_lane": wrong,
        "latency_ms_median": 1e3 * _pct(lat_s, 50), "latency_ms_p95": 1e3 * _pct(lat_s, 95),
        "latency_periods_median": _pct(lat_periods, 50), "latency_periods_p95": _pct(lat_periods, 95),
        "budget_used_median": _pct(budget, 50), "budget_used_p95": _pct(budget, 95),
        "budget_used_max": float(max(budget)) if budget else math.nan,
        "score": float(np.mean(per_flight)) if per_flight else math.nan,
    }


def leaderboard(outcomes: list[dict]) -> list[dict]:
    rows = []
    for m in dict.fromkeys(o["monitor"] for o in outcomes):
        row = {"monitor": m, **metrics([o for o in outcomes if o["monitor"] == m])}
        rows.append(row)
    return sorted(rows, key=lambda r: -r["score"])


def format_leaderboard(rows: list[dict]) -> str:
    wn = max([16] + [len(r["monitor"]) for r in rows])
    head = (f"{'monitor':<{wn}} {'score':>6} {'damaging':>9} {'all OMF':>8} {'false/h':>8} {'wrong':>5} "
            f"{'lat ms':>7} {'lat per':>7} {'budget max':>10}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['monitor']:<{wn}} {r['score']:6.3f} {r['damaging_detected']:>4}/{r['damaging_total']:<4} "
                     f"{r['omf_detected']:>3}/{r['omf_total']:<4} {r['false_passivations_per_flight_hour']:8.2f} "
                     f"{r['wrong_lane']:>5} {r['latency_ms_median']:7.0f} {r['latency_periods_median']:7.2f} "
                     f"{r['budget_used_max']:10.3f}")
    return "\n".join(lines)


# ------------------------------------------------------------------ figures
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
                    dmg = next(k for k in outcomes if k["monitor"] == "keep" and k["seed"] == o["seed"])["structure_spent"]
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


# ------------------------------------------------------------------ entry point
def main(suite: str = "dev", monitors: str = "all", policy: str | None = None, json_path: str | None = None,
         csv_path: str | None = None, plots_dir: str | None = None, jobs: int | None = None, n: int | None = None,
         backend: str = "local", address: str | None = None, force: bool = False) -> int:
    """The benchmark from the command line. Output paths are checked before anything is flown (an
    existing file is refused unless ``force``); files are written atomically, JSON strictly."""
    from .backends import check_backend
    from .outputs import atomic_write_csv, atomic_write_json, check_output_dir, check_output_path
    check_backend(backend)
    if address and backend != "ray":
        raise ValueError(f"address = {address!r} applies to backend 'ray' only (give --backend ray)")
    scenarios = suite_scenarios(suite, n)
    if json_path and csv_path and os.path.abspath(json_path) == os.path.abspath(csv_path):
        raise ValueError(f"--json and --csv are the same file {json_path!r}")
    if json_path:
        check_output_path(json_path, force, "--json")
    if csv_path:
        check_output_path(csv_path, force, "--csv")
    if plots_dir:
        check_output_dir(plots_dir, "--plots")
    specs = monitor_specs(monitors)
    if policy:
        specs.append(f"policy:{policy}")
    digest = suite_hash(scenarios)
    print(f"suite {suite!r}: {len(scenarios)} scenarios, hash {digest}; monitors: {specs}; backend {backend}")
    t0 = time.perf_counter()
    outcomes = run_suite(scenarios, specs, jobs=jobs, progress=sys.stderr.isatty(), backend=backend, address=address)
    rows = [r for r in leaderboard(outcomes) if r["monitor"] != "keep" or monitors == "keep"]
    print(format_leaderboard(rows))
    print(f"benchmark computed in {time.perf_counter() - t0:.1f} s")
    result = {"suite": suite, "suite_hash": digest, "n_scenarios": len(scenarios), "results": rows}
    if json_path:
        atomic_write_json(json_path, result)
        print(f"wrote {json_path}")
    if csv_path:
        atomic_write_csv(csv_path, rows)
        print(f"wrote {csv_path}")
    if plots_dir:
        files = benchmark_plots(outcomes, plots_dir)
        print(f"wrote {len(files)} figures to {plots_dir}")
    return 0
