"""``python -m train --algo retune --init DETECTOR --tuning-suites S[,S...] --out DIR``: the same
network with its decision rule chosen again, on other tuning suites.

A detector's rule (threshold, persistence) is chosen on the keep-flights of its tuning suites
(``train.detector.tune_rule``). When the tuning set grows (``wide_dev`` beside ``dev`` and
``stress_dev``), the network need not be trained again: this replays it on the new tuning flights,
chooses the rule there by the same selection, and writes a new folder with the same
``detector.npz``, the new rule and table, and a card that keeps the original card and says where
the rule came from. Only tuning suites are accepted (``train.supervised.TUNING_SUITES``).
"""
from __future__ import annotations

import json
import os
import time

from monitors.learned import DetectorNets, load_nets

from . import detector as D
from .model_io import versions
from .supervised import (DEFAULT_TUNING_SUITES, check_detector_outputs, check_tuning_suites, tune_and_report,
                         tuning_flights, tuning_tool_main)


def run(init: str, out: str, tuning_suites=DEFAULT_TUNING_SUITES, data: str | None = None, tune_scale: float = 1.0,
        command: list[str] | None = None, log=print) -> str:
    """Write ``out``: ``init``'s network with the rule chosen on ``tuning_suites``."""
    nets, card0 = load_nets(init, "--init")
    tuning_suites = check_tuning_suites(tuning_suites)
    check_detector_outputs(out, data)
    t0 = time.perf_counter()
    log(f"decision rule of {init} on {' + '.join(tuning_suites)} keep-flights")
    tune_fl = tuning_flights(data, tune_scale, log, tuning_suites)
    rule, table, chosen = tune_and_report(nets, None, tune_fl, log)
    card = {k: v for k, v in card0.items() if k not in ("format", "architecture", "members", "decision_rule")}
    card.update({
        "name": os.path.basename(os.path.normpath(out)),
        "retuned_from": {"path": os.path.abspath(init), "name": card0.get("name"),
                         "decision_rule": card0.get("decision_rule"),
                         "tuning_suites": (card0.get("data") or {}).get("tuning_suites")},
        "data": {**(card0.get("data") or {}), "tuning_suites": list(tuning_suites), "tuning_scale": tune_scale,
                 "tuning_flights": len(tune_fl)},
        "rule_on_tuning_suites": chosen,
        "retune": {"command": command or [], "wall_time_s": round(time.perf_counter() - t0, 1), "versions": versions()},
    })
    folder = init if os.path.isdir(init) else os.path.dirname(init)
    extra = {}
    curve = os.path.join(folder, "curve.json")
    if os.path.exists(curve):
        with open(curve) as fh:
            extra["curve.json"] = json.load(fh)
    D.write_detector(out, nets, None, rule, card, {**extra, "rule_table.json": table},
                     DetectorNets.member_origins(card0) or None)
    log(f"wrote {out}/ in {time.perf_counter() - t0:.0f} s")
    return out


def main(argv: list[str]) -> int:
    return tuning_tool_main(
        argv, "retune", __doc__,
        lambda ap: ap.add_argument("--init", required=True, metavar="DETECTOR",
                                   help="the detector folder whose network is kept"),
        lambda a, command: run(a.init, a.out, a.tuning_suites, a.data, command=command))
