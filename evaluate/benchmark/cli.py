"""``python -m evaluate benchmark``: score monitors and policies on a fixed suite (docs/benchmark.md)."""
from __future__ import annotations

import os
import sys
import time

from monitors.registry import monitor_specs

from ..outputs import atomic_write_csv, atomic_write_json, check_output_dir, check_output_path
from ..scaleout.backends import check_backend
from .flights import fly_suite
from .plots import benchmark_plots
from .scoring import format_leaderboard, leaderboard
from .suites import suite_hash, suite_scenarios


def main(suite: str = "dev", monitors: str = "all", policy: str | None = None, json_path: str | None = None,
         csv_path: str | None = None, plots_dir: str | None = None, jobs: int | None = None, n: int | None = None,
         backend: str = "local", address: str | None = None, force: bool = False) -> int:
    """The benchmark from the command line. Output paths are checked before anything is flown (an
    existing file is refused unless ``force``); files are written atomically, JSON strictly."""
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
    outcomes = fly_suite(scenarios, specs, jobs=jobs, progress=sys.stderr.isatty(), backend=backend, address=address)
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
