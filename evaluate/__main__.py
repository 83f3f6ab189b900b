"""Command line: ``python -m evaluate COMMAND ...`` (validate, benchmark, campaign, tune, bench, dataset,
calibrate, convergence, damage-map, observability, targets).

``python -m evaluate`` alone is the main job: the validation report and the ``dev`` benchmark of
all built-in monitors, written to a report folder (``report/``; ``--out DIR`` to change it).
"""
import os

# The benchmark parallelises over processes (one flight per core); BLAS threads inside each only fight
# for the same cores: a learned monitor's small matrix products ran ~6x slower with OpenBLAS's default
# threads on 2 busy cores. Set before numpy loads; a user's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402


FORCE_HELP = "overwrite existing output files (default: refuse, before computing anything)"


def build_parser():
    ap = argparse.ArgumentParser(prog="python -m evaluate", description=__doc__)
    sub = ap.add_subparsers(dest="command")
    v = sub.add_parser("validate", help="recompute the thesis's published results (the validation rows)")
    v.add_argument("--json", metavar="FILE", help="write the rows as a JSON list")
    v.add_argument("--plots", metavar="DIR", help="write the thesis figures as PNG into DIR")
    v.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    v.add_argument("--force", action="store_true", help=FORCE_HELP)
    c = sub.add_parser("calibrate", help="refit the loop-speed calibration (nominal STEP_P15/M25 and FR rows only)")
    c.add_argument("--json", metavar="FILE", help="write the scan as JSON")
    c.add_argument("--jobs", type=int, default=None)
    c.add_argument("--force", action="store_true", help=FORCE_HELP)
    cv = sub.add_parser("convergence", help="halve the integrator step and report how far each row moves")
    cv.add_argument("--jobs", type=int, default=None)
    dm = sub.add_parser("damage-map", help="which OMFs are damaging, by type, amplitude and frequency")
    dm.add_argument("--out", metavar="DIR", default="docs/figures", help="where the figures go")
    dm.add_argument("--json", metavar="FILE")
    dm.add_argument("--jobs", type=int, default=None)
    dm.add_argument("--force", action="store_true", help=FORCE_HELP)
    bm = sub.add_parser("benchmark", help="score monitors / policies on a fixed scenario suite")
    bm.add_argument("--suite", default="dev", help="smoke | dev | test | large | stress_dev | stress | sweep | wide_dev | wide | stress_b | wide_b | "
                    "stress_c | wide_c | stress_d | wide_d | stress_e | stress_f | stress_g | stress_h (evaluate.benchmark.suites.SUITES)")
    bm.add_argument("--monitors", default="all", help="all | name | module:Class, comma-separated (module:Class "
                    "imports that module: trusted code only)")
    bm.add_argument("--policy", metavar="FILE", help="a saved SB3 policy (.zip, with config.yml and vecnormalize.json "
                    "beside it) or a learned detector folder (detector.json + detector.npz) to score beside the "
                    "monitors; read as data, nothing in it is executed (docs/security.md)")
    bm.add_argument("--json", metavar="FILE")
    bm.add_argument("--csv", metavar="FILE")
    bm.add_argument("--plots", metavar="DIR")
    bm.add_argument("--jobs", type=int, default=None)
    bm.add_argument("--n", type=int, default=None, help="number of scenarios (smoke/dev/test); default the suite's")
    bm.add_argument("--force", action="store_true", help=FORCE_HELP)
    bm.add_argument("--backend", default="local",
                    help="local (process pool, default) | ray (pip install -e '.[ray]')")
    bm.add_argument("--address", default=None,
                    help="Ray cluster: auto | ray://HOST:10001 (default: a local Ray instance)")
    cp = sub.add_parser("campaign",
                        help="run or resume a declared grid / Monte-Carlo campaign (YAML): shards + summary")
    cp.add_argument("spec", help="campaign spec, YAML or JSON (campaigns/*.yml, docs/scaleout.md); its module:Class "
                    "monitors and policy: files are loaded (trusted files only, docs/security.md)")
    cp.add_argument("--out", metavar="DIR", default=None, help="output folder (default results/NAME)")
    cp.add_argument("--backend", default=None, help="local | ray (default: the spec's execution.backend, else local)")
    cp.add_argument("--address", default=None, help="Ray cluster: auto | ray://HOST:10001 (a cluster runs what its "
                    "clients send: keep it on a trusted network)")
    cp.add_argument("--jobs", type=int, default=None,
                    help="local worker processes / local Ray CPUs (default all cores)")
    cp.add_argument("--max-shards", type=int, default=None, help="compute at most N missing shards, then stop")
    cp.add_argument("--rebuild", action="store_true", help="discard the shards and summary of a different spec in "
                    "--out (only the campaign's own files)")
    cp.add_argument("--ship-code", action="store_true",
                    help="ray: upload this checkout's packages to the workers (runtime_env py_modules)")
    cp.add_argument("--dry-run", action="store_true", help="validate the spec and print its size only (imports no "
                    "module:Class, loads no policy file)")
    tu = sub.add_parser("tune", help="Ray Tune over a monitor's thresholds, S-N score on dev (a policy's "
                                     "hyperparameters: python -m train tune)")
    tsub = tu.add_subparsers(dest="what")
    tm = tsub.add_parser("monitor", help="tune a monitor's thresholds (spaces from evaluate/benchmark/tuning.py)")
    tm.add_argument("--monitor", required=True, help="built-in monitor name")
    tm.add_argument("--search", default="grid",
                    help="grid (evaluate/benchmark/tuning.py values) | random (log-uniform around them)")
    tm.add_argument("--samples", type=int, default=8, help="random search: number of trials")
    tm.add_argument("--n", type=int, default=24, help="dev scenarios per trial (the full dev suite is 200)")
    tm.add_argument("--seed", type=int, default=0, help="random search seed")
    tm.add_argument("--address", default=None, help="Ray cluster: auto | ray://HOST:10001")
    tm.add_argument("--jobs", type=int, default=None, help="CPUs of a local Ray instance (default all cores)")
    tm.add_argument("--out", metavar="DIR", default="results/tune", help="Ray Tune storage and best-config JSON")
    tm.add_argument("--force", action="store_true", help="overwrite an existing best-config JSON in --out")
    sk = sub.add_parser("soak", help="many random flights at the edges (tolerances x4, OMFs at their maxima, "
                                     "random and rule-based actions): NaN / divergence / exception counts")
    sk.add_argument("--n", type=int, default=10_000, help="number of flights (default 10000)")
    sk.add_argument("--out", metavar="DIR", default="results/soak", help="shards and summary.json (resumable)")
    sk.add_argument("--seed", type=int, default=0)
    sk.add_argument("--duration-s", type=float, default=10.0, help="flight length, s (default 10, the generator's)")
    sk.add_argument("--shard-size", type=int, default=50, help="flights per shard file")
    sk.add_argument("--jobs", type=int, default=None, help="local worker processes / local Ray CPUs")
    sk.add_argument("--backend", default="local", help="local | ray")
    sk.add_argument("--address", default=None, help="Ray cluster: auto | ray://HOST:10001")
    sk.add_argument("--max-shards", type=int, default=None, help="compute at most N missing shards, then stop")
    ds = sub.add_parser("dataset", help="record flights of a monitor / policy into a Minari dataset (docs/datasets.md)")
    ds.add_argument("--monitor", required=True, help="name | module:Class | policy:FILE (trusted files only)")
    ds.add_argument("--suite", default=None, help="smoke | dev | test | sweep (with --n: its first N flights)")
    ds.add_argument("--n", type=int, default=None, help="without --suite: N scenarios of the default generator")
    ds.add_argument("--seed", type=int, default=0, help="without --suite: the first generated scenario's seed")
    ds.add_argument("--out", metavar="DIR", required=True, help="datasets folder (MINARI_DATASETS_PATH)")
    ds.add_argument("--format", default="hdf5", help="hdf5 | arrow")
    ds.add_argument("--id", default=None, help="Minari dataset id (default hydro_omf/SUITE-MONITOR-v0)")
    ds.add_argument("--no-reference", action="store_true",
                    help="do not fly the 'keep' reference first (the 'damaging' label is then known only at the "
                         "end of flights nobody passivated)")
    ds.add_argument("--force", action="store_true", help="replace an existing dataset of the same id")
    ds.add_argument("--measure", action="store_true",
                    help="measure the recording overhead over the plain env and the size per flight instead")
    la = sub.add_parser("observability", help="how well an observer that knows the rig could detect an OMF "
                        "and tell a liquid one's lane (d' against the healthy twin and the mirror, evaluate/model/omf_observability.py)")
    la.add_argument("--suite", required=True, help="the suite the flights are in (evaluate.benchmark.suites.SUITES)")
    la.add_argument("--seeds", required=True, help="comma-separated seeds of the suite's OMF flights")
    la.add_argument("--frequencies", default=None, help="comma-separated OMF frequencies, Hz, to fly each flight at too")
    la.add_argument("--window-s", type=float, default=None, help="at most this long after the onset (default: to "
                    "the time the budget is spent, else the flight's end)")
    la.add_argument("--json", metavar="FILE")
    la.add_argument("--force", action="store_true", help=FORCE_HELP)
    tg = sub.add_parser("targets", help="a learned detector's recorded evaluations (its eval.json) against the "
                        "learned-monitor targets, per suite and pooled over its fresh stress draws (nothing flown)")
    tg.add_argument("detector", metavar="DETECTOR", help="a learned detector folder, e.g. policies/cnn_omf_six18k")
    tg.add_argument("--records", metavar="DIR", default=None, help="the folder whose */eval.json hold the rows "
                    "(default: the detector's parent, policies/)")
    tg.add_argument("--json", metavar="FILE")
    tg.add_argument("--force", action="store_true", help=FORCE_HELP)
    b = sub.add_parser("bench", help="speed of the numba plant")
    b.add_argument("--json", metavar="FILE", help="write the numbers as JSON")
    b.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per measurement")
    b.add_argument("--force", action="store_true", help=FORCE_HELP)
    return ap


def shipped_policy():
    """The trained policy the repo ships (policies/<name>/model.zip), if the train extra can load it;
    otherwise None, with a printed note saying why it is left out."""
    import glob
    import importlib.util
    import os
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    found = sorted(glob.glob(os.path.join(root, "policies", "*", "model.zip")))
    if not found:
        return None
    missing = [m for m in ("torch", "stable_baselines3", "yaml") if importlib.util.find_spec(m) is None]
    if missing:
        print(f"note: the shipped policy {os.path.relpath(found[0], root)} is not scored: it needs the train "
              f"extra ({', '.join(missing)} missing; pip install torch==2.13.0 && pip install -e '.[train]')")
        return None
    rel = os.path.relpath(found[0])
    return found[0] if rel.startswith("..") else rel


def shipped_detectors() -> list[str]:
    """The learned detectors the repo ships (policies/<name>/detector.json): numpy only, always scored."""
    import glob
    import os
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    found = sorted(os.path.dirname(p) for p in glob.glob(os.path.join(root, "policies", "*", "detector.json")))
    return [os.path.relpath(p) if not os.path.relpath(p).startswith("..") else p for p in found]


def report(out_dir: str = "report", jobs=None, suite: str = "dev") -> int:
    """The main job: validation rows and figures, then the benchmark of every built-in monitor, the
    shipped learned detectors and the shipped SB3 policy (when the train extra is installed), and the
    shipped detectors' recorded held-out rows against the learned-monitor targets (``targets.txt``)."""
    import os
    import time

    from monitors.registry import monitor_specs

    from .benchmark.cli import main as bmmain
    from .model.validate import main as vmain
    t0 = time.perf_counter()
    os.makedirs(out_dir, exist_ok=True)
    # the report folder is regenerated as a whole: its files are overwritten (force)
    vmain(os.path.join(out_dir, "validation.json"), os.path.join(out_dir, "figures", "validation"), jobs, True)
    detectors = shipped_detectors()
    specs = ",".join(monitor_specs("all") + [f"policy:{p}" for p in detectors])
    bmmain(suite, specs, shipped_policy(), os.path.join(out_dir, "results.json"),
           os.path.join(out_dir, "results.csv"), os.path.join(out_dir, "figures", "benchmark"), jobs, force=True)
    from .benchmark.targets import write_recorded_summary
    lines = write_recorded_summary(out_dir, detectors)  # their recorded held-out rows, judged
    print("\n".join(lines + [f"(the shipped detectors' recorded held-out rows: {out_dir}/targets.txt)"]))
    print(f"report written to {out_dir}/ in {time.perf_counter() - t0:.0f} s")
    return 0


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("--out", "--jobs"):
        ap = argparse.ArgumentParser(prog="python -m evaluate")
        ap.add_argument("--out", default="report")
        ap.add_argument("--jobs", type=int, default=None)
        a = ap.parse_args(argv)
        return report(a.out, a.jobs)
    args = build_parser().parse_args(argv)
    try:
        return _run(args)
    except (ValueError, ImportError) as exc:  # bad input or a missing extra: one line, not a traceback
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _check_outputs(args) -> None:
    """The command's output files checked before its (heavy) modules are even imported."""
    from .outputs import check_output_path
    for opt in ("json", "csv"):
        if getattr(args, opt, None):
            check_output_path(getattr(args, opt), getattr(args, "force", False), f"--{opt}")


def _numbers(option: str, text, kind) -> list:
    """A comma-separated list of numbers (``kind``), or ValueError naming ``option``."""
    if text is None:
        return []
    try:
        return [kind(x) for x in str(text).split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"{option}: comma-separated {kind.__name__} values, got {text!r}") from None


def _run(args):
    _check_outputs(args)
    if args.command == "validate":
        from .model.validate import main as vmain
        return vmain(args.json, args.plots, args.jobs, args.force)
    if args.command == "calibrate":
        from .model.calibrate import main as cmain
        return cmain(args.json, args.jobs, args.force)
    if args.command == "convergence":
        from .model.validate import convergence
        return convergence(args.jobs)
    if args.command == "damage-map":
        from .model.damage_map import main as dmain
        dmain(args.out, args.json, args.jobs, force=args.force)
        return 0
    if args.command == "benchmark":
        from .benchmark.cli import main as bmmain
        return bmmain(args.suite, args.monitors, args.policy, args.json, args.csv, args.plots, args.jobs, args.n,
                      args.backend, args.address, args.force)
    if args.command == "campaign":
        from .scaleout.campaign import main as cpmain
        from .scaleout.backends import ship_code_runtime_env
        return cpmain(args.spec, args.out, args.backend, args.jobs, args.address, args.max_shards, args.rebuild,
                      ship_code_runtime_env() if args.ship_code else None, args.dry_run)
    if args.command == "tune":
        from .scaleout import ray_tune
        if args.what == "monitor":
            return ray_tune.main_monitor(args.monitor, args.search, args.samples, args.n, args.seed, args.out,
                                         args.address, args.jobs, args.force)
        build_parser().parse_args(["tune", "--help"])
    if args.command == "soak":
        from .scaleout.soak import main as smain
        return smain(args.n, args.out, args.seed, args.duration_s, args.shard_size, args.backend, args.jobs,
                     args.address, args.max_shards)
    if args.command == "dataset":
        from .benchmark.datasets import main as dsmain
        return dsmain(args.monitor, args.suite, args.n, args.out, args.format, args.id, args.seed,
                      not args.no_reference, args.force, args.measure)
    if args.command == "observability":
        from .model.omf_observability import main as lamain
        return lamain(args.suite, _numbers("--seeds", args.seeds, int), _numbers("--frequencies", args.frequencies, float),
                      args.window_s, args.json, args.force)
    if args.command == "targets":
        from .benchmark.targets import main as tmain
        return tmain(args.detector, args.records, args.json, args.force)
    if args.command == "bench":
        from .speed import main as bmain
        return bmain(args.json, args.seconds, args.force)
    return 2


if __name__ == "__main__":
    sys.exit(main())
