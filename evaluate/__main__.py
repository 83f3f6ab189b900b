"""Command line: ``python -m evaluate [validate|benchmark|bench|calibrate|convergence|damage-map] ...``.

``python -m evaluate`` alone is the main job: the validation report and the ``dev`` benchmark of
all built-in monitors, written to a report folder (``report/``; ``--out DIR`` to change it).
"""
import argparse
import sys


def build_parser():
    ap = argparse.ArgumentParser(prog="python -m evaluate", description=__doc__)
    sub = ap.add_subparsers(dest="command")
    v = sub.add_parser("validate", help="recompute the thesis's published results (VALIDATION.md rows)")
    v.add_argument("--json", metavar="FILE", help="write the rows as a JSON list")
    v.add_argument("--plots", metavar="DIR", help="write the thesis figures as PNG into DIR")
    v.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    c = sub.add_parser("calibrate", help="refit the loop-speed calibration (nominal STEP_P15/M25 and FR rows only)")
    c.add_argument("--json", metavar="FILE", help="write the scan as JSON")
    c.add_argument("--jobs", type=int, default=None)
    cv = sub.add_parser("convergence", help="halve the integrator step and report how far each row moves")
    cv.add_argument("--jobs", type=int, default=None)
    dm = sub.add_parser("damage-map", help="which OMFs are damaging, by type, amplitude and frequency")
    dm.add_argument("--out", metavar="DIR", default="docs/figures", help="where the figures go")
    dm.add_argument("--json", metavar="FILE")
    dm.add_argument("--jobs", type=int, default=None)
    bm = sub.add_parser("benchmark", help="score monitors / policies on a fixed scenario suite")
    bm.add_argument("--suite", default="dev", help="smoke | dev | test | sweep")
    bm.add_argument("--monitors", default="all", help="all | name | module:Class, comma-separated")
    bm.add_argument("--policy", metavar="FILE", help="a saved SB3 policy (.zip) to score beside the monitors")
    bm.add_argument("--json", metavar="FILE")
    bm.add_argument("--csv", metavar="FILE")
    bm.add_argument("--plots", metavar="DIR")
    bm.add_argument("--jobs", type=int, default=None)
    bm.add_argument("--n", type=int, default=None, help="number of scenarios (smoke/dev/test); default the suite's")
    b = sub.add_parser("bench", help="speed of the numba plant")
    b.add_argument("--json", metavar="FILE", help="write the numbers as JSON")
    b.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per measurement")
    return ap


def report(out_dir: str = "report", jobs=None, suite: str = "dev") -> int:
    """The main job: validation rows and figures, then the benchmark of every built-in monitor."""
    import os
    import time

    from .benchmark import main as bmmain
    from .validate import main as vmain
    t0 = time.perf_counter()
    os.makedirs(out_dir, exist_ok=True)
    vmain(os.path.join(out_dir, "validation.json"), os.path.join(out_dir, "figures", "validation"), jobs)
    bmmain(suite, "all", None, os.path.join(out_dir, "results.json"), os.path.join(out_dir, "results.csv"),
           os.path.join(out_dir, "figures", "benchmark"), jobs)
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
    if args.command == "validate":
        from .validate import main as vmain
        return vmain(getattr(args, "json", None), getattr(args, "plots", None), getattr(args, "jobs", None))
    if args.command == "calibrate":
        from .calibrate import main as cmain
        return cmain(args.json, args.jobs)
    if args.command == "convergence":
        from .validate import convergence
        return convergence(args.jobs)
    if args.command == "damage-map":
        from .damage_map import main as dmain
        dmain(args.out, args.json, args.jobs)
        return 0
    if args.command == "benchmark":
        from .benchmark import main as bmmain
        return bmmain(args.suite, args.monitors, args.policy, args.json, args.csv, args.plots, args.jobs, args.n)
    if args.command == "bench":
        from .bench import main as bmain
        return bmain(args.json, args.seconds)
    return 2


if __name__ == "__main__":
    sys.exit(main())
