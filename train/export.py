"""``python -m train.export RUN/model.zip DEST``: a small inference copy of a trained policy.

Copies model.zip with the optimizer's running moments dropped (a fresh optimizer state: the weights,
hyperparameters and normalisation are unchanged, so the actions are identical; resume from the run's
own checkpoints, not from an export), vecnormalize.pkl, config.yml, versions.json and, when present,
best/eval.json as eval.json. This is how ``policies/<name>/`` is made.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys


def export(src: str, dest: str) -> str:
    from evaluate.policy import _read_config, load_model
    if not os.path.isfile(src):
        raise ValueError(f"model {src!r} does not exist")
    folder = os.path.dirname(os.path.abspath(src))
    cfg = _read_config(os.path.join(folder, "config.yml")) or {}
    model = load_model(src, cfg.get("algo"))
    opt = model.policy.optimizer
    model.policy.optimizer = type(opt)(model.policy.parameters(), **opt.defaults)
    os.makedirs(dest, exist_ok=True)
    model.save(os.path.join(dest, "model.zip"))
    for name in ("vecnormalize.pkl", "config.yml", "versions.json", "eval.json"):
        if os.path.exists(os.path.join(folder, name)):
            shutil.copy(os.path.join(folder, name), os.path.join(dest, name))
    # a best/ model: the run's versions.json sits one folder up
    up = os.path.dirname(folder)
    if not os.path.exists(os.path.join(dest, "versions.json")) and os.path.exists(os.path.join(up, "versions.json")):
        shutil.copy(os.path.join(up, "versions.json"), os.path.join(dest, "versions.json"))
    with open(os.path.join(dest, "export.json"), "w") as fh:
        json.dump({"source": os.path.relpath(os.path.abspath(src)), "optimizer_state": "reset (inference copy)"},
                  fh, indent=2)
    return dest


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m train.export", description=__doc__)
    ap.add_argument("model", help="a run's model.zip (or best/model.zip, a checkpoint's model.zip)")
    ap.add_argument("dest", help="destination folder, e.g. policies/ppo_ff")
    a = ap.parse_args(argv)
    d = export(a.model, a.dest)
    size = sum(os.path.getsize(os.path.join(d, f)) for f in os.listdir(d))
    print(f"exported {a.model} -> {d}/ ({size / 1024:.0f} KiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
