"""``python -m train --algo supervised|bc|dagger``: a learned OMF detector, end to end.

1. fly the training mixture as keep-flights (``train.detector.training_mixture``: the default
   generator and every stress family, with seeds of their own), or load them from ``--data DIR``;
2. label every decision step: ``supervised`` from the simulator's truth (the failed lane once the
   OMF is active), ``bc`` from a teacher monitor flown on the same observation stream (its latched
   decision), ``dagger`` as ``bc`` and then rounds in which the learner decides and the teacher
   labels the steps the learner visits (up to and a little beyond its own passivation), the network
   trained on from where the previous round left it;
3. train the temporal CNN (lane-mirror augmentation) for ``--minutes``;
4. replay the numpy detector on keep-flights of ``dev`` and ``stress_dev`` (never ``test``,
   ``large`` or ``stress``) and choose the decision rule there (``train.detector.tune_rule``);
5. write the detector folder: ``detector.npz`` (weights), ``detector.json`` (architecture, rule,
   card: data, steps, wall time, the command, versions), ``curve.json`` and ``rule_table.json``.
"""
from __future__ import annotations

import contextlib
import os
import sys
import time

import numpy as np

from evaluate.benchmark.stress import FAMILY_SUITES, family_scenarios
from evaluate.benchmark.suites import suite_scenarios
from evaluate.outputs import check_output_dir
from hydro_env.env_core import FEATURE_SCALE
from monitors.learned import CHANNEL_SETS
from monitors.registry import make_monitor

from . import detector as D
from .model_io import versions

LEARNED_ALGOS = ("supervised", "bc", "dagger")


def teacher_labels(fl: D.Flights, teacher_spec: str) -> np.ndarray:
    """(F, steps) labels from a teacher monitor flown on each keep-flight's observation stream
    (rebuilt from the recorded frames: equal to the env's to within 1 ulp of float32): 0 before its
    first passivation, the lane it passivates from then on."""
    steps = fl.budget.shape[1] - 1
    labels = np.zeros((len(fl), steps), np.int64)
    teacher = make_monitor(teacher_spec)
    for f in range(len(fl)):
        teacher.reset(int(fl.seeds[f]))
        obs0 = np.repeat((fl.frames[f, :1] / FEATURE_SCALE).astype(np.float32), D.DECISION_FRAMES, axis=0).ravel()
        a = int(teacher.act(obs0))  # the action on the reset observation is latched at frame 1
        if a:
            labels[f, :] = a
            continue
        for k in range(steps):
            j = 1 + D.DECISION_FRAMES * k
            obs = (fl.frames[f, j:j + D.DECISION_FRAMES] / FEATURE_SCALE).astype(np.float32).ravel()
            a = int(teacher.act(obs))
            if a:
                labels[f, k:] = a
                break
    labels[D.decision_steps(fl)[:, None] <= np.arange(steps)[None, :]] = -1  # past a flight's end: unused
    return labels


def cached_flights(data: str | None, name: str, make, log=print) -> D.Flights:
    """Keep-flights ``name`` from the cache folder ``data`` (``<data>/<name>.npz``) when there, else
    ``make()``, saved there (atomically) when ``data`` is given. Runs side by side that share ``data``
    record a missing file once: the first holds ``<name>.npz.lock`` while it records, the others wait
    for it and load what it wrote."""
    path = os.path.join(data, f"{name}.npz") if data else None
    if not path:
        return make()
    if os.path.exists(path):  # written only by os.replace: if there, complete
        log(f"loading {path}")
        return D.Flights.load(path)
    os.makedirs(data, exist_ok=True)
    with _file_lock(path + ".lock", f"{path} is being recorded by another run; waiting for it", log):
        if os.path.exists(path):
            log(f"loading {path}")
            return D.Flights.load(path)
        fl = make()
        fl.save(path)
    return fl


@contextlib.contextmanager
def _file_lock(path: str, waiting: str, log=print):
    """An exclusive advisory lock on ``path`` (POSIX ``flock``; no lock where there is none), logging
    ``waiting`` when another process holds it."""
    try:
        import fcntl
    except ImportError:  # not POSIX: runs sharing a cache record it each, and the last write wins
        yield
        return
    with open(path, "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            log(waiting)
            fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


TUNING_SUITES = ("dev", "stress_dev", "wide_dev")  # the suites a decision rule may be chosen on
DEFAULT_TUNING_SUITES = ("dev", "stress_dev")


def check_tuning_suites(suites, what: str = "--tuning-suites") -> tuple[str, ...]:
    """``suites`` (a comma-separated string or a sequence) as a tuple of tuning suites; a held-out suite is refused."""
    names = tuple(x.strip() for x in suites.split(",")) if isinstance(suites, str) else tuple(suites)
    bad = [x for x in names if x not in TUNING_SUITES]
    if not names or bad or len(set(names)) != len(names):
        raise ValueError(f"{what} must be distinct names from {list(TUNING_SUITES)} (never test, large, stress, wide "
                         f"or sweep), got {list(names)}")
    return names


def check_detector_outputs(out: str, data: str | None = None) -> None:
    """``--out`` a folder a detector may be written to (not holding one already) and ``--data`` (if
    given) a folder the keep-flight cache may be written to; ValueError naming the option otherwise."""
    check_output_dir(out, "--out")
    if os.path.exists(os.path.join(out, "detector.json")):
        raise ValueError(f"--out {out!r} already holds a detector; choose another folder or delete it")
    if data is not None:
        check_output_dir(data, "--data")


def tuning_tool_main(argv: list[str], algo: str, description: str, add_arguments, call, out: bool = True) -> int:
    """The command line of a tool that writes a detector folder with a rule chosen on tuning suites
    (``retune``, ``ensemble``): ``--algo``, the tool's own arguments (``add_arguments(parser)``),
    ``--tuning-suites``, ``--data``, ``--out`` (``out`` False: a tool that writes no detector has
    none); ``call(args, command)`` does the work. A ValueError is printed as the one-line error it is,
    exit status 2."""
    import argparse
    ap = argparse.ArgumentParser(prog=f"python -m train --algo {algo}", description=description,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algo", required=True, choices=(algo,))
    add_arguments(ap)
    ap.add_argument("--tuning-suites", default=",".join(DEFAULT_TUNING_SUITES),
                    help="comma-separated suites the rule is chosen on: dev, stress_dev, wide_dev")
    ap.add_argument("--data", metavar="DIR", help="cache of the tuning keep-flights (.npz)")
    if out:
        ap.add_argument("--out", required=True, metavar="DIR", help="the detector folder to write")
    a = ap.parse_args(argv)
    try:
        call(a, ["python", "-m", "train", *argv])
    except ValueError as exc:
        print(f"python -m train: error: {exc}", file=sys.stderr)
        return 2
    return 0


def tuning_flights(data: str | None, tune_scale: float = 1.0, log=print,
                   suites=DEFAULT_TUNING_SUITES) -> D.Flights:
    """The keep-flights the decision rule is chosen on: ``dev``, ``stress_dev`` and (if asked)
    ``wide_dev``, never a held-out suite, at ``tune_scale`` of their size, cached in ``data``."""
    sfx = "" if tune_scale == 1.0 else f"_x{tune_scale:g}"

    def scenarios(name):
        if name == "dev":
            return suite_scenarios("dev", max(1, int(round(200 * tune_scale))))
        return family_scenarios(name, FAMILY_SUITES[name][1] * tune_scale)  # stress_dev, wide_dev

    return D.Flights.concat([cached_flights(data, name + sfx, lambda: D.fly_keep(scenarios(name), family=name), log)
                             for name in check_tuning_suites(suites)])


def tune_and_report(weights, arch: dict | None, tune_fl: D.Flights, log=print):
    """The decision rule chosen on the tuning flights for the exported network (its arrays and
    architecture) or a ``DetectorNets``: (rule, table, chosen row); the row also holds the
    networks' ``near_misses`` there (``train.detector.near_misses``)."""
    return choose_rule(D.probability_traces(weights, arch, tune_fl), tune_fl, log)


def choose_rule(traces, tune_fl: D.Flights, log=print):
    """:func:`tune_and_report` from the networks' probability traces on the tuning flights."""
    rule, table = D.tune_rule(traces, tune_fl)
    chosen = next(r for r in table if r["threshold"] == rule.threshold and r["persistence"] == rule.persistence)
    chosen = {**chosen, "near_misses": D.near_misses(traces, tune_fl)}
    log(f"  rule: threshold {rule.threshold}, persistence {rule.persistence}: {chosen}")
    return rule, table, chosen


def run(algo: str, out: str, teacher: str | None = None, minutes: float = 15.0, data: str | None = None,
        data_scale: float = 1.0, seed: int = 0, dagger_rounds: int = 2, command: list[str] | None = None,
        tune_scale: float = 1.0, window_frames: int = 250, mirror_augment: bool = True, updates: int = 100_000,
        mixture: str = "standard", tuning_suites=DEFAULT_TUNING_SUITES, channel_set: str = "base",
        torch_threads: int = 2, log=print) -> str:
    if algo not in LEARNED_ALGOS:
        raise ValueError(f"--algo: {algo!r} is not a learned-detector algorithm; allowed: {list(LEARNED_ALGOS)}")
    if algo in ("bc", "dagger") and not teacher:
        raise ValueError(f"--algo {algo} needs --teacher (a monitor: a built-in name such as fusion, or module:Class)")
    if not (isinstance(minutes, (int, float)) and 0 < minutes <= 600):
        raise ValueError(f"--minutes must be a number in (0, 600], got {minutes!r}")
    if not (isinstance(data_scale, (int, float)) and 0 < data_scale <= 10):
        raise ValueError(f"--data-scale must be a number in (0, 10], got {data_scale!r}")
    tuning_suites = check_tuning_suites(tuning_suites)
    if mixture not in D.TRAINING_MIXTURES:
        raise ValueError(f"--mixture must be one of {list(D.TRAINING_MIXTURES)}, got {mixture!r}")
    if not (isinstance(updates, int) and 1 <= updates <= 10_000_000):
        raise ValueError(f"--updates must be an integer in [1, 10000000], got {updates!r}")
    if channel_set not in CHANNEL_SETS:
        raise ValueError(f"--channel-set must be one of {list(CHANNEL_SETS)}, got {channel_set!r}")
    if not (isinstance(torch_threads, int) and 1 <= torch_threads <= 256):
        raise ValueError(f"--torch-threads must be an integer in [1, 256], got {torch_threads!r}")
    w_min = D.min_window_frames()
    if not (isinstance(window_frames, int) and w_min <= window_frames <= 5000):
        raise ValueError(f"--window-frames must be an integer in [{w_min}, 5000] (computer frames of 2 ms), "
                         f"got {window_frames!r}")
    if not (isinstance(dagger_rounds, int) and 0 <= dagger_rounds <= 20):
        raise ValueError(f"--dagger-rounds must be an integer in [0, 20], got {dagger_rounds!r}")
    if not (isinstance(tune_scale, (int, float)) and 0 < tune_scale <= 1):
        raise ValueError(f"tune_scale must be a number in (0, 1], got {tune_scale!r}")
    if os.path.exists(os.path.join(out, "detector.json")):
        raise ValueError(f"--out {out!r} already holds a detector; choose another folder or delete it")
    os.makedirs(out, exist_ok=True)
    t_start = time.perf_counter()

    def cached(name, make):
        return cached_flights(data, name, make, log)

    log(f"[1/4] training flights ({mixture} mixture, scale {data_scale})")
    sfx = "" if data_scale == 1.0 else f"_x{data_scale:g}"
    # the standard part is cached once for every mixture; the wide families beside it
    train_fl = cached("train" + sfx, lambda: D.collect_training_flights(data_scale, log=log))
    if mixture == "wide":
        standard = {name for name, _g, _n in D.training_mixture(data_scale)}
        train_fl = D.Flights.concat([train_fl, cached("train_wide_extra" + sfx, lambda: D.collect_training_flights(
            data_scale, log=log, mixture="wide", skip=tuple(standard)))])
    t_data = time.perf_counter() - t_start
    log(f"  {len(train_fl)} flights ({int((train_fl.lane > 0).sum())} OMF, {int(train_fl.damaging.sum())} damaging) "
        f"in {t_data:.0f} s")

    log(f"[2/4] tuning flights: {' + '.join(tuning_suites)} keep-flights")
    tune_fl = tuning_flights(data, tune_scale, log, tuning_suites)
    if algo == "supervised":
        labels = D.step_labels(train_fl)[1]
    else:
        log(f"  teacher labels from {teacher}")
        labels = teacher_labels(train_fl, teacher)
    cfg = D.TrainConfig(minutes=float(minutes) / (1 + (dagger_rounds if algo == "dagger" else 0)), seed=seed,
                        window_frames=int(window_frames), mirror_augment=bool(mirror_augment),
                        max_updates=int(updates), channel_set=channel_set, torch_threads=torch_threads)
    log(f"[3/4] training ({cfg.minutes:.1f} min per round)")
    net, arch, curve, schedule = D.train_network(train_fl, labels, cfg, log=log)
    schedules = [schedule]
    if algo == "dagger":
        for r in range(dagger_rounds):
            weights = D.as_nets(net.export(), arch)
            traces = D.probability_traces(weights, arch, train_fl)
            rule, _ = D.tune_rule(traces, train_fl)
            visited = np.full(labels.shape, -1, np.int64)
            for f in range(len(train_fl)):
                k, _lane = D.first_action(traces[f], rule)
                stop = labels.shape[1] if k < 0 else min(labels.shape[1], k + 25)
                visited[f, :stop] = labels[f, :stop]
            log(f"  dagger round {r + 1}: training on the {int((visited >= 0).sum())} steps the learner visits "
                f"(teacher labels)")
            net, arch, more, schedule = D.train_network(train_fl, visited, cfg, log=log, start=(net, arch))
            curve.extend(more)
            schedules.append(schedule)
    weights_arrays = net.export()
    t_train = time.perf_counter() - t_start - t_data
    log(f"[4/4] decision rule on {' + '.join(tuning_suites)}")
    rule, table, chosen = tune_and_report(weights_arrays, arch, tune_fl, log)
    card = {
        "name": os.path.basename(os.path.normpath(out)), "algo": algo, "teacher": teacher, "seed": seed,
        "data": {"mixture_name": mixture,
                 "mixture": [{"family": n, "flights": k} for n, _g, k in D.training_mixture(data_scale, mixture)],
                 "flights": len(train_fl), "omf_flights": int((train_fl.lane > 0).sum()),
                 "damaging_flights": int(train_fl.damaging.sum()), "labelled_steps": int((labels >= 0).sum()),
                 "tuning_suites": list(tuning_suites), "tuning_scale": tune_scale,
                 "tuning_flights": len(tune_fl), "seed_names": "train/<family>/i"},
        "training": {**{k: v for k, v in vars(cfg).items()}, "updates": curve[-1]["update"] if curve else 0,
                     # the horizon each round's cosine ran over, and whether its updates or the minutes ended it
                     "schedule": schedules if algo == "dagger" else schedules[0]},
        "wall_time_s": {"data": round(t_data, 1), "training": round(t_train, 1),
                        "total": round(time.perf_counter() - t_start, 1)},
        "rule_on_tuning_suites": chosen, "command": command or [], "versions": versions(),
    }
    D.write_detector(out, weights_arrays, arch, rule, card, {"curve.json": curve, "rule_table.json": table})
    log(f"wrote {out}/ in {time.perf_counter() - t_start:.0f} s")
    return out


def main(argv: list[str]) -> int:
    import argparse
    ap = argparse.ArgumentParser(prog="python -m train --algo supervised|bc|dagger", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algo", required=True, choices=LEARNED_ALGOS)
    ap.add_argument("--teacher", help="bc / dagger: the teacher monitor (built-in name or module:Class)")
    ap.add_argument("--minutes", type=float, default=15.0, help="optimisation wall-clock budget (default 15): the updates it holds at the rate "
                         "measured at the start set the schedule's horizon when fewer than --updates")
    ap.add_argument("--data", metavar="DIR", help="cache of recorded keep-flights (.npz), reused when present")
    ap.add_argument("--data-scale", type=float, default=1.0, help="scale of the training mixture (default 1)")
    ap.add_argument("--mixture", default="standard", choices=D.TRAINING_MIXTURES,
                    help="standard: the default generator and the stress families; wide: also the wide families "
                         "past the stress design (docs/learned_monitors.md)")
    ap.add_argument("--dagger-rounds", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--window-frames", type=int, default=250, help="frames (2 ms) the network sees (default 250)")
    ap.add_argument("--no-mirror", action="store_true", help="no lane-mirror augmentation (an ablation)")
    ap.add_argument("--channel-set", default="base", choices=tuple(CHANNEL_SETS),
                    help="the network's inputs: base (13 channels) or valve_residual (base + each lane's "
                         "valve-model velocity residual; docs/learned_monitors.md)")
    ap.add_argument("--updates", type=int, default=100_000,
                    help="the optimiser updates the learning-rate schedule runs over (default 100000; fewer when "
                         "--minutes holds fewer); with a --minutes that holds them, the run depends on the seed "
                         "and data only")
    ap.add_argument("--torch-threads", type=int, default=2,
                    help="torch's threads for the optimisation (default 2). The weights depend on it; two "
                         "1-thread trainings side by side outrun two 2-thread ones on 2 cores (python -m train.speed)")
    ap.add_argument("--tuning-suites", default=",".join(DEFAULT_TUNING_SUITES),
                    help=f"comma-separated suites the decision rule is chosen on, from {list(TUNING_SUITES)} "
                         f"(default {','.join(DEFAULT_TUNING_SUITES)})")
    ap.add_argument("--out", required=True, metavar="DIR", help="the detector folder to write")
    a = ap.parse_args(argv)
    try:
        run(a.algo, a.out, a.teacher, a.minutes, a.data, a.data_scale, a.seed, a.dagger_rounds,
            ["python", "-m", "train", *argv], window_frames=a.window_frames, mirror_augment=not a.no_mirror,
            updates=a.updates, mixture=a.mixture, tuning_suites=a.tuning_suites, channel_set=a.channel_set,
            torch_threads=a.torch_threads)
    except ValueError as exc:
        print(f"python -m train: error: {exc}", file=sys.stderr)
        return 2
    return 0
