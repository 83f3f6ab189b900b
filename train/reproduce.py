"""``python -m train.reproduce DETECTOR --out DIR [--jobs N] [--data DIR] [--dry-run]``: build a
shipped detector again from scratch, with the commands its card gives, and time it end to end.

Why. A card's training time is a claim about the recipe; summing the wall times its members logged
on other days (some beside other work) only estimates it. This runs the card's recipe as one job on
this machine and writes what it took.

What it does. The commands are the card's ``reproduce.commands`` (an ensemble's: one per member, then
the ensemble), or its ``command`` (a single detector). Only ``python -m train`` commands are run (a
card is data, not a script). They run in ``--out``: their relative ``--out`` and ``--data`` folders
land there. A command waits for every earlier command whose ``--out`` it names (an ensemble waits
for its members); the others run ``--jobs`` at a time. The default is as many as the cores hold at
the recipe's torch threads (``--torch-threads``, 2 when not given): one 2-thread member at a time on
2 cores, where two of them side by side ran 6-8x slower in all (``python -m train.speed``); a
``--jobs`` that asks for more threads than the cores is run, with a warning.
Members that share a ``--data`` folder record its keep-flights once (``train.supervised.cached_flights``
locks the cache file while it is written). ``--data DIR`` replaces every command's ``--data`` with an
existing cache (the flights are then loaded, not recorded: the time is then of the training alone).
At the end ``reproduce.json`` holds each command's start, end and wall time, the total, and how far
the rebuilt detector's weights and rule are from the card's (the same seeds, data and thread
counts give the same updates, since the schedule's horizon is fixed before training; a member
whose ``--minutes`` held fewer than its ``--updates`` on this machine, or whose budget ended it,
differs). A failed command stops the run (exit status 1) with the times so far written; the folders it wrote are kept.
An interrupt or SIGTERM stops the commands still running and writes ``reproduce.json`` with status
``stopped`` and their times so far.
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import subprocess
import sys
import threading
import time

from monitors.learned import GATING_ROLES

MAX_JOBS = 16
TRAIN_COMMAND = ["python", "-m", "train"]  # the only commands a card's recipe may hold


def recipe(card: dict, what: str = "DETECTOR") -> list[list[str]]:
    """The card's commands as argument lists (``python -m train ...`` only); ValueError otherwise."""
    rep = card.get("reproduce") or {}
    raw = rep.get("commands") if isinstance(rep, dict) else None
    if raw is None:
        raw = [card["command"]] if card.get("command") else []
    cmds = [shlex.split(c) if isinstance(c, str) else list(c) for c in raw]
    if not cmds:
        raise ValueError(f"{what}: the card gives no command to train it again (no 'reproduce.commands' nor 'command')")
    for c in cmds:
        if c[:3] != TRAIN_COMMAND or not all(isinstance(a, str) for a in c):
            raise ValueError(f"{what}: the card's command {c!r} is not a 'python -m train ...' command; only those are run")
        if option(c, "--out") is None:
            raise ValueError(f"{what}: the card's command {' '.join(c)!r} has no --out")
    return cmds


def option(cmd: list[str], name: str) -> str | None:
    """The value of ``name`` in ``cmd`` (``--name V`` or ``--name=V``), None when absent."""
    for i, a in enumerate(cmd):
        if a == name and i + 1 < len(cmd):
            return cmd[i + 1]
        if a.startswith(name + "="):
            return a.split("=", 1)[1]
    return None


def with_option(cmd: list[str], name: str, value: str) -> list[str]:
    """``cmd`` with ``name``'s value replaced by ``value`` (added when absent)."""
    out, i, found = [], 0, False
    while i < len(cmd):
        a = cmd[i]
        if a == name and i + 1 < len(cmd):
            out += [name, value]
            i, found = i + 2, True
            continue
        if a.startswith(name + "="):
            out.append(f"{name}={value}")
            i, found = i + 1, True
            continue
        out.append(a)
        i += 1
    return out if found else out + [name, value]


def dependencies(cmds: list[list[str]]) -> list[set[int]]:
    """For each command, the earlier commands it waits for: those whose ``--out`` it names in any
    argument (a comma-separated list counts item by item)."""
    outs = [os.path.normpath(option(c, "--out")) for c in cmds]
    deps = []
    for j, c in enumerate(cmds):
        named = {os.path.normpath(x) for a in c[3:] for x in a.split(",") if x}
        named.discard(outs[j])
        deps.append({i for i in range(j) if outs[i] in named})
    return deps


SELF_CONTAINED_ALGOS = ("supervised", "bc", "dagger")  # a network whose one command trains it from flights


def combined_recipe(member_cards: list[dict], algo: str, tuning_suites, out: str,
                    roles: dict[str, list[int]] | None = None) -> dict | None:
    """The commands that build an ensemble (``roles`` None) or a gated detector (``roles``:
    ``{"isolator": [j...], "gate": [j...]}``) from scratch: each member's own training command, its
    ``--data`` made ``data`` and its ``--out`` ``runs/<its folder>``, then the combining command.
    None when a member's card has no self-contained ``python -m train --algo supervised|bc|dagger``
    command (a fine-tuned or retuned network needs its chain: give the commands by hand)."""
    cmds, outs = [], []
    for c in member_cards:
        cmd = [str(a) for a in (c.get("command") or [])]
        if cmd[:3] != TRAIN_COMMAND or option(cmd, "--algo") not in SELF_CONTAINED_ALGOS or not option(cmd, "--out"):
            return None
        name = os.path.basename(os.path.normpath(option(cmd, "--out")))
        mine = f"runs/{name}"
        k = 2
        while mine in outs:
            mine, k = f"runs/{name}_{k}", k + 1
        if option(cmd, "--data"):
            cmd = with_option(cmd, "--data", "data")
        cmds.append(shlex.join(with_option(cmd, "--out", mine)))
        outs.append(mine)
    if roles is None:
        parts = ["--members", ",".join(outs)]
    else:
        parts = [a for r in GATING_ROLES for a in (f"--{r}", ",".join(outs[j] for j in roles[r]))]
    last = [*TRAIN_COMMAND, "--algo", algo, *parts, "--tuning-suites", ",".join(tuning_suites),
            "--data", "data", "--out", f"runs/{os.path.basename(os.path.normpath(out))}"]
    return {"commands": cmds + [shlex.join(last)],
            "note": "written by the tool from its members' cards: each member's training command, then this "
                    "detector's; python -m train.reproduce runs them (members side by side) and times them"}


def _weight_difference(card_folder: str, built_folder: str) -> dict:
    """How far the rebuilt detector is from the card's: the largest absolute weight difference over
    the arrays both hold, in all and per member (``member<j>.`` keys), the arrays only one holds, and
    whether the decision rules are the same."""
    import numpy as np
    per: dict[str, float] = {}
    with np.load(os.path.join(card_folder, "detector.npz")) as a, np.load(os.path.join(built_folder, "detector.npz")) as b:
        shared = sorted(set(a.files) & set(b.files))
        for k in shared:
            d = float(np.max(np.abs(a[k].astype(np.float64) - b[k]))) if a[k].shape == b[k].shape else float("inf")
            group = k.split(".", 1)[0] if k.startswith("member") else "network"
            per[group] = max(per.get(group, 0.0), d)
        only = sorted(set(a.files) ^ set(b.files))
    rules = []
    for f in (card_folder, built_folder):
        with open(os.path.join(f, "detector.json")) as fh:
            rules.append(json.load(fh).get("decision_rule"))
    return {"max_abs_weight_difference": max(per.values(), default=None), "by_member": per,
            "arrays_compared": len(shared), "arrays_in_one_only": only,
            "card_rule": rules[0], "built_rule": rules[1], "same_rule": rules[0] == rules[1]}


def torch_threads(cmd: list[str]) -> int:
    """The torch threads a recipe command trains with (the training commands' default 2, 1 for the
    commands that combine trained networks in numpy); ValueError for a value that is not one."""
    if option(cmd, "--algo") not in SELF_CONTAINED_ALGOS:
        return 1
    v = option(cmd, "--torch-threads")
    if v is None:
        return 2
    if not (v.isdigit() and int(v) >= 1):
        raise ValueError(f"the card's command {' '.join(cmd)!r} has --torch-threads {v!r}; allowed: an integer >= 1")
    return int(v)


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system tells it)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def run(detector: str, out: str, jobs: int | None = None, data: str | None = None, dry_run: bool = False, log=print) -> dict:
    """Run ``detector``'s recipe in ``out`` (see the module docstring); the timing record."""
    from evaluate.outputs import atomic_write_json, check_output_dir
    card_path = os.path.join(detector, "detector.json")
    if not os.path.isfile(card_path):
        raise ValueError(f"DETECTOR {detector!r}: no detector.json there")
    with open(card_path) as fh:
        card = json.load(fh)
    cmds = recipe(card, f"DETECTOR {detector!r}")
    cores = usable_cores()
    try:
        threads_each = [torch_threads(c) for c in cmds]
    except ValueError as exc:
        raise ValueError(f"DETECTOR {detector!r}: {exc}") from None
    threads = max(threads_each)
    asked = jobs is not None
    if jobs is None:
        jobs = max(1, min(MAX_JOBS, cores // threads))
    if not (isinstance(jobs, int) and 1 <= jobs <= MAX_JOBS):
        raise ValueError(f"--jobs must be an integer in [1, {MAX_JOBS}], got {jobs!r}")
    if data is not None:
        if not os.path.isdir(data):
            raise ValueError(f"--data {data!r} is not a folder (an existing keep-flight cache)")
        cmds = [with_option(c, "--data", os.path.abspath(data)) if option(c, "--data") else c for c in cmds]
    check_output_dir(out, "--out")
    if os.path.isdir(out) and os.listdir(out):
        raise ValueError(f"--out {out!r} is not empty; the recipe is run in a new or empty folder")
    deps = dependencies(cmds)
    if jobs * threads > cores:
        log(f"warning: {f'--jobs {jobs}' if asked else 'one command at a time'} x {threads} torch threads is more "
            f"threads than the {cores} core(s); side by side they slow each other (python -m train.speed)")
    for j, c in enumerate(cmds):
        log(f"[{j}] {' '.join(c)}" + (f"   (after {sorted(deps[j])})" if deps[j] else ""))
    record = {"detector": os.path.abspath(detector), "name": card.get("name"), "jobs": jobs, "cores": cores,
              "torch_threads": threads_each, "data": data,
              "commands": [], "total_s": None, "status": "dry run" if dry_run else "running"}
    if dry_run:
        return record
    os.makedirs(out, exist_ok=True)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [os.path.dirname(os.path.dirname(os.path.abspath(__file__)))] + os.environ.get("PYTHONPATH", "").split(os.pathsep)
    ).rstrip(os.pathsep)}
    t0 = time.time()
    rows = [{"command": " ".join(c), "start_s": None, "end_s": None, "wall_s": None, "returncode": None} for c in cmds]
    record["commands"] = rows
    running: dict[int, subprocess.Popen] = {}
    logs = {}
    done: set[int] = set()
    failed = None

    def stop(signum, _frame):  # SIGTERM (a background job ignores SIGINT): stop as an interrupt does
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, stop) if threading.current_thread() is threading.main_thread() else None
    try:
        while len(done) < len(cmds) and failed is None:
            for j, c in enumerate(cmds):
                if j in done or j in running or len(running) >= jobs or not deps[j] <= done:
                    continue
                logs[j] = open(os.path.join(out, f"command_{j}.log"), "w")
                running[j] = subprocess.Popen([sys.executable, *c[1:]], cwd=out, env=env, stdout=logs[j],
                                              stderr=subprocess.STDOUT)
                rows[j]["start_s"] = round(time.time() - t0, 1)
                log(f"  started [{j}] at {rows[j]['start_s']} s")
            time.sleep(1.0)
            for j, p in list(running.items()):
                rc = p.poll()
                if rc is None:
                    continue
                logs[j].close()
                del running[j]
                rows[j].update(end_s=round(time.time() - t0, 1), returncode=rc)
                rows[j]["wall_s"] = round(rows[j]["end_s"] - rows[j]["start_s"], 1)
                log(f"  finished [{j}] in {rows[j]['wall_s']} s (exit {rc})")
                if rc != 0:
                    failed = j
                done.add(j)
            atomic_write_json(os.path.join(out, "reproduce.json"), record, indent=1)
    finally:  # after a failure (or an interrupt): the others are stopped, their times kept as such
        for j, p in running.items():
            p.terminate()
            p.wait()
            logs[j].close()
            rows[j].update(end_s=round(time.time() - t0, 1), returncode="stopped")
        if running:
            atomic_write_json(os.path.join(out, "reproduce.json"), {**record, "status": "stopped",
                                                                    "total_s": round(time.time() - t0, 1)}, indent=1)
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    record["total_s"] = round(time.time() - t0, 1)
    if failed is not None:
        record["status"] = f"command [{failed}] failed (exit {rows[failed]['returncode']}); see command_{failed}.log"
    else:
        record["status"] = "done"
        built = os.path.join(out, option(cmds[-1], "--out"))
        if os.path.isfile(os.path.join(built, "detector.npz")) and os.path.isfile(os.path.join(detector, "detector.npz")):
            record["against_card"] = _weight_difference(detector, built)
    atomic_write_json(os.path.join(out, "reproduce.json"), record, indent=1)
    log(f"{record['status']}: {record['total_s']} s in all; {os.path.join(out, 'reproduce.json')}")
    return record


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m train.reproduce", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("detector", metavar="DETECTOR", help="a detector folder whose card gives its commands")
    ap.add_argument("--out", required=True, metavar="DIR", help="a new or empty folder the recipe runs in")
    ap.add_argument("--jobs", type=int, default=None,
                    help="commands run side by side (default: the cores over the recipe's torch threads)")
    ap.add_argument("--data", metavar="DIR", help="an existing keep-flight cache to use instead of recording one")
    ap.add_argument("--dry-run", action="store_true", help="print the commands and their order, run nothing")
    a = ap.parse_args(argv)
    try:
        record = run(a.detector, a.out, a.jobs, a.data, a.dry_run)
    except ValueError as exc:
        print(f"python -m train.reproduce: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print(f"python -m train.reproduce: stopped ({exc or 'interrupt'}); the times so far are in "
              f"{os.path.join(a.out, 'reproduce.json')}", file=sys.stderr)
        return 1
    return 0 if record["status"] in ("done", "dry run") else 1


if __name__ == "__main__":
    sys.exit(main())
