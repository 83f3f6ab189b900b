"""``python -m train.export RUN/model.zip DEST``: a small inference copy of a trained policy.

Copies model.zip with the optimizer's running moments dropped (a fresh optimizer state: the weights,
hyperparameters and normalisation are unchanged, so the actions are identical; resume from the run's
own checkpoints, not from an export), vecnormalize.json, config.yml, versions.json and, when present,
best/eval.json as eval.json. This is how ``policies/<name>/`` is made. The model is read the safe way
(monitors.policy.load_model: nothing in the zip is executed).

``python -m train.export --convert-stats RUN/vecnormalize.pkl --trusted-pickle`` rewrites a legacy
pickled VecNormalize as vecnormalize.json beside it. Unpickling runs any code the file holds:
trusted files only.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys

from evaluate.outputs import atomic_write_json
from monitors.policy import LEGACY_NORM_STATS_FILE, NORM_STATS_FILE, load_model
from monitors.policy_format import read_config

from .model_io import convert_legacy_norm_stats


def export(src: str, dest: str) -> str:
    if not os.path.isfile(src):
        raise ValueError(f"model {src!r} does not exist")
    folder = os.path.dirname(os.path.abspath(src))
    cfg = read_config(os.path.join(folder, "config.yml"))
    if cfg is None:
        raise ValueError(f"model {src!r}: no config.yml beside it (the policy is rebuilt from it)")
    if not os.path.exists(os.path.join(folder, NORM_STATS_FILE)) and \
            os.path.exists(os.path.join(folder, LEGACY_NORM_STATS_FILE)):
        raise ValueError(f"{os.path.join(folder, LEGACY_NORM_STATS_FILE)} is a pickle; convert it first (trusted files "
                         f"only): python -m train.export --convert-stats FILE --trusted-pickle")
    model = load_model(src, cfg)  # a fresh optimizer: the Adam moments are not read
    os.makedirs(dest, exist_ok=True)
    model.save(os.path.join(dest, "model.zip"))
    for name in (NORM_STATS_FILE, "config.yml", "versions.json", "eval.json"):
        if os.path.exists(os.path.join(folder, name)):
            shutil.copy(os.path.join(folder, name), os.path.join(dest, name))
    # a best/ model: the run's versions.json sits one folder up
    up = os.path.dirname(folder)
    if not os.path.exists(os.path.join(dest, "versions.json")) and os.path.exists(os.path.join(up, "versions.json")):
        shutil.copy(os.path.join(up, "versions.json"), os.path.join(dest, "versions.json"))
    atomic_write_json(os.path.join(dest, "export.json"),
                      {"source": os.path.relpath(os.path.abspath(src)), "optimizer_state": "reset (inference copy)"})
    return dest


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m train.export", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model", nargs="?", help="a run's model.zip (or best/model.zip, a checkpoint's model.zip)")
    ap.add_argument("dest", nargs="?", help="destination folder, e.g. policies/ppo_ff")
    ap.add_argument("--convert-stats", metavar="PKL", help="rewrite a legacy vecnormalize.pkl as vecnormalize.json")
    ap.add_argument("--trusted-pickle", action="store_true",
                    help="with --convert-stats: unpickle the file (it can run any code: trusted files only)")
    a = ap.parse_args(argv)
    try:
        if a.convert_stats:
            print(f"wrote {convert_legacy_norm_stats(a.convert_stats, trusted=a.trusted_pickle)}")
            return 0
        if not (a.model and a.dest):
            ap.error("give MODEL and DEST (or --convert-stats PKL --trusted-pickle)")
        d = export(a.model, a.dest)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    size = sum(os.path.getsize(os.path.join(d, f)) for f in os.listdir(d))
    print(f"exported {a.model} -> {d}/ ({size / 1024:.0f} KiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
