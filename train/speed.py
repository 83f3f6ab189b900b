"""``python -m train.speed [--updates N] [--channel-set S] [--json FILE]``: how fast a detector
network trains on this machine, alone and side by side, measured in one run.

Why. A recipe of several networks is as fast as the way its members share the cores: torch's
threads scale poorly on this network (one 512-window update is ~1.1 GFLOP in small convolutions)
and two 2-thread trainings side by side oversubscribe 2 cores. This measures, for each layout of
``processes x torch threads`` that fits in twice the cores, the optimiser updates per second of each
training and of all together, as ratios to one training with all the cores' threads: the
numbers a recipe's ``--jobs`` and ``--torch-threads`` are chosen from.

How. Each training is ``train.detector.train_network`` itself (the sampling of windows, the input
channels, the lane mirror, the forward and backward passes and AdamW) for ``--updates`` updates on
the keep-flights of the ``smoke`` suite (flown once; the cost of an update does not depend on
how many flights it draws from), in processes started together (a barrier). A training's rate is
its updates over its loop's own time (``schedule.loop_s``; the throw-away calibration before it
excluded); the rate in all is every update of the layout over the time from the first loop's
start to the last one's end.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

from monitors.learned import CHANNEL_SETS

from .reproduce import usable_cores


def layouts(cores: int) -> list[tuple[int, int]]:
    """(processes, torch threads per process): every layout of up to the cores' threads per process
    and processes x threads <= 2 x cores, one training at all the cores' threads first (the baseline)."""
    out = [(1, cores)]
    for p in range(1, 2 * cores + 1):
        for t in range(1, cores + 1):
            if p * t <= 2 * cores and (p, t) != (1, cores):
                out.append((p, t))
    return out


def _train(path: str, channel_set: str, threads: int, updates: int, barrier, queue) -> None:
    """One training of the layout: ("ok", (loop start, loop end)) on the machine's monotonic clock,
    or ("error", what), on ``queue``; a failure breaks the barrier, so that the others do not wait."""
    try:
        from train import detector as D
        fl = D.Flights.load(path)
        cfg = D.TrainConfig(window_frames=125, max_updates=updates, minutes=600, seed=0, torch_threads=threads,
                            channel_set=channel_set)
        labels = D.step_labels(fl)[1]
        barrier.wait(timeout=600)
        _net, _arch, _curve, schedule = D.train_network(fl, labels, cfg, log=lambda *a: None)
        end = time.perf_counter()  # CLOCK_MONOTONIC: one clock for every process of the machine
        queue.put(("ok", (end - schedule["loop_s"], end)))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, which raises
        barrier.abort()
        queue.put(("error", f"{type(exc).__name__}: {exc}"))


def _spans(procs, queue, what: str) -> list[tuple[float, float]]:
    """The (start, end) of each of the layout's training loops; RuntimeError naming ``what`` when
    one fails or dies."""
    import queue as queues
    got = []
    while len(got) < len(procs):
        try:
            got.append(queue.get(timeout=1.0))
        except queues.Empty:
            if not any(p.is_alive() for p in procs) and queue.empty():
                break
    for p in procs:
        p.join(timeout=10)
        if p.is_alive():
            p.terminate()
    errors = [m for k, m in got if k != "ok"]
    if errors or len(got) < len(procs):
        raise RuntimeError(f"train.speed: a training of the layout {what} failed: "
                           f"{errors[0] if errors else 'it exited without a result'}")
    return [span for _k, span in got]


def measure(updates: int = 150, channel_set: str = "valve_residual", cores: int | None = None, log=print) -> dict:
    import multiprocessing as mp

    from evaluate.benchmark.suites import suite_scenarios
    from train import detector as D
    if not (isinstance(updates, int) and 30 <= updates <= 100_000):
        raise ValueError(f"--updates must be an integer in [30, 100000], got {updates!r}")
    if channel_set not in CHANNEL_SETS:
        raise ValueError(f"--channel-set must be one of {list(CHANNEL_SETS)}, got {channel_set!r}")
    cores = cores or usable_cores()
    ctx = mp.get_context("spawn")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "smoke.npz")
        D.fly_keep(suite_scenarios("smoke"), family="smoke").save(path)
        for p, t in layouts(cores):
            barrier, queue = ctx.Barrier(p), ctx.Queue()
            procs = [ctx.Process(target=_train, args=(path, channel_set, t, updates, barrier, queue)) for _ in range(p)]
            for pr in procs:
                pr.start()
            spans = _spans(procs, queue, f"{p} x {t}")
            rates = sorted(updates / max(b - a, 1e-9) for a, b in spans)
            # in all: every update over the time from the first loop's start to the last one's end (a
            # training that ends early leaves the cores to the others; a sum of rates would count it twice)
            in_all = p * updates / max(max(b for _a, b in spans) - min(a for a, _b in spans), 1e-9)
            rows.append({"processes": p, "torch_threads": t, "threads_in_all": p * t,
                         "updates_per_s_each": [round(r, 2) for r in rates], "updates_per_s_in_all": round(in_all, 2)})
            log(f"  {p} x {t} thread(s): {in_all:6.1f} updates/s in all ({', '.join(f'{r:.1f}' for r in rates)})")
    base = rows[0]["updates_per_s_in_all"]
    for r in rows:
        r["ratio_to_one_training_on_all_cores"] = round(r["updates_per_s_in_all"] / base, 3)
    best = max(rows, key=lambda r: r["updates_per_s_in_all"])
    return {"cores": cores, "channel_set": channel_set, "updates_per_training": updates, "window_frames": 125,
            "batch_size": D.TrainConfig().batch_size, "layouts": rows,
            "fastest": {"processes": best["processes"], "torch_threads": best["torch_threads"],
                        "ratio_to_one_training_on_all_cores": best["ratio_to_one_training_on_all_cores"]}}


def main(argv=None) -> int:
    from evaluate.outputs import atomic_write_json, check_output_path
    ap = argparse.ArgumentParser(prog="python -m train.speed", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--updates", type=int, default=150, help="updates per training and layout (default 150)")
    ap.add_argument("--channel-set", default="valve_residual", choices=CHANNEL_SETS)
    ap.add_argument("--json", metavar="FILE", help="the measurements, as JSON")
    a = ap.parse_args(argv)
    try:
        if a.json:
            check_output_path(a.json, what="--json")
        out = measure(a.updates, a.channel_set)
    except ValueError as exc:
        print(f"python -m train.speed: error: {exc}", file=sys.stderr)
        return 2
    f = out["fastest"]
    print(f"fastest: {f['processes']} training(s) x {f['torch_threads']} thread(s), "
          f"{f['ratio_to_one_training_on_all_cores']}x one training on all {out['cores']} cores")
    if a.json:
        atomic_write_json(a.json, out, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
