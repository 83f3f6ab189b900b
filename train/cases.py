"""``python -m train.cases DETECTOR --suite S [--data DIR] [--json FILE]``: the flights a learned
detector gets wrong on a suite, one by one, with when the keep flight spent its budget.

Analysis only, after a detector has been chosen (it tunes nothing): the suite's keep-flights are
replayed with the detector's own rule (``train.detector.replay_outcomes``), and every damaging OMF
not caught, every wrong-lane, early and false passivation is listed with its family, OMF, onset,
the time the keep flight spent its budget and whether that was before the onset (no monitor can
then catch it without an early passivation), and when the rule acted, on which lane and with how
much of the budget used (the time the passivation is latched, as the replay's detection time), and
what the detector's mean said: the largest probability of the failed
lane and of the other lane between the onset and the spending of the budget, and the decision steps
between the two (a flight with one or two has no room for a persistence rule). Each damaging OMF
flight's healthy twin (the same scenario without the OMF) is flown too: the cases say when it spends
the budget, and the damaging flights are counted, caught and in all, with those whose twin spends
it too (damaging without their OMF) apart. The suite's healthy flights whose keep-flight spends its budget with no
OMF at all (the two healthy actuators' force fight alone) are counted by family: there keeping
both actuators spends the budget, and passivating one is still a false passivation. The replay
stops the budget at the passivation, so budget that one actuator spends alone after a right
passivation is not seen here; the benchmark (the env flown to its end) counts that flight as missed.
"""
from __future__ import annotations

import json
import math
import sys

import numpy as np

from evaluate.benchmark.scoring import caught
from evaluate.benchmark.stress import FAMILY_SUITES, family_of
from evaluate.benchmark.suites import SUITES, suite_scenarios
from evaluate.outputs import atomic_write_json, check_output_path
from monitors.learned import DecisionRule, load_nets

from . import detector as D
from .supervised import cached_flights


def suite_families(suite: str, scenarios: list) -> list[str]:
    """The family of each of the suite's scenarios (the suite's own name where it has none)."""
    return family_of(scenarios, suite) if suite in FAMILY_SUITES else [suite] * len(scenarios)


def check_suite(suite: str) -> str:
    if suite not in SUITES:
        raise ValueError(f"--suite: unknown suite {suite!r}; allowed: {list(SUITES)}")
    return suite


def suite_keep_flights(suite: str, data: str | None = None) -> tuple[D.Flights, list[str]]:
    """``suite``'s keep-flights (cached in ``data`` as ``cases_<suite>.npz``) and each flight's family."""
    scenarios = suite_scenarios(check_suite(suite))
    fl = cached_flights(data, f"cases_{suite}", lambda: D.fly_keep(scenarios, family=suite))
    return fl, suite_families(suite, scenarios)


def budget_spent_step(budget: np.ndarray) -> int | None:
    """The first decision step of a keep-flight's budget row (``Flights.budget[i]``) at which it is
    spent, None if never."""
    spent = np.flatnonzero(budget >= 1.0)
    return None if spent.size == 0 else int(spent[0])


def healthy_twins_spent_at(suite: str, fl: D.Flights, data: str | None = None) -> dict[int, float | None]:
    """seed -> when the healthy twin of each damaging OMF flight of ``suite`` (the same scenario
    without its OMF, flown with both actuators kept; cached in ``data`` as ``cases_<suite>_twins.npz``)
    spends its budget, in s (None: it never does; a twin that diverged is left out, as ``fly_keep``
    says). A twin that spends it marks a flight that is
    damaging without its OMF: the force fight of the manoeuvre and the rig alone."""
    by_seed = {s.seed: s for s in suite_scenarios(check_suite(suite))}
    foreign = [int(s) for s in fl.seeds[fl.damaging] if int(s) not in by_seed]
    if foreign:
        raise ValueError(f"healthy_twins_spent_at: flights {foreign[:3]} are not flights of {suite!r}")
    twins = [by_seed[int(s)].healthy_twin() for s in fl.seeds[fl.damaging]]
    tw = cached_flights(data, f"cases_{suite}_twins", lambda: D.fly_keep(twins, family=suite))
    extra = set(int(x) for x in tw.seeds) - set(int(x) for x in fl.seeds[fl.damaging])
    if extra:
        raise ValueError(f"--data: {data}/cases_{suite}_twins.npz holds twins of flights that are not "
                         f"this suite's damaging ones (seeds {sorted(extra)[:3]}); remove it to fly them again")
    dt = D.DECISION_FRAMES * D.FRAME_S
    steps = [budget_spent_step(b) for b in tw.budget]
    return {int(seed): None if k is None else round(float(k * dt), 3) for seed, k in zip(tw.seeds, steps)}


def peak_probabilities(trace: np.ndarray, fl: D.Flights, i: int, spent_step: int | None) -> dict:
    """What the detector's mean said on flight ``i`` (``trace``: its (steps, 3) probabilities): the
    largest probability of the failed lane and of the other lane over the decision steps at which an
    action after the onset would still keep the budget (to the last flown when it is never spent;
    None when there is no such step), and the number of those steps (None for a budget never spent);
    for a healthy flight, the largest probability of either lane over it."""
    dt = D.DECISION_FRAMES * D.FRAME_S
    stop = min(trace.shape[0], int(D.flown_steps(fl, trace.shape[0])[i]))
    if fl.lane[i] == 0:
        return {"max_p_either_lane": round(float(trace[:stop, 1:].max(initial=0.0)), 4)}
    # trace step k: the window ending at budget step k + 1, acted on there; an action at step k still
    # keeps the budget when budget[k + 1] < 1, i.e. k <= spent_step - 2
    first = int(math.ceil(float(fl.onset_s[i]) / dt - 1e-9))  # the first budget step at or after the onset
    last = stop if spent_step is None else min(stop, spent_step - 1)
    seg = trace[max(first - 1, 0):max(last, 0)]
    steps = None if spent_step is None else max(spent_step - first, 0)
    if len(seg) == 0:  # no step between the onset and the spent budget (or the flight's end)
        return {"max_p_failed_lane": None, "max_p_other_lane": None, "steps_onset_to_spent": steps}
    lane = int(fl.lane[i])
    return {"max_p_failed_lane": round(float(seg[:, lane].max()), 4),
            "max_p_other_lane": round(float(seg[:, 3 - lane].max()), 4), "steps_onset_to_spent": steps}


def cases(detector: str, suite: str, data: str | None = None) -> dict:
    """The replay row and the wrong cases of ``detector`` on ``suite``."""
    nets, card = load_nets(detector, "DETECTOR")
    check_suite(suite)
    rule = DecisionRule(**card["decision_rule"])
    fl, family = suite_keep_flights(suite, data)
    traces = D.probability_traces(nets, None, fl)
    dt = D.DECISION_FRAMES * D.FRAME_S
    twin_spent = healthy_twins_spent_at(suite, fl, data)
    rows = []
    outcomes = D.replay_outcomes(traces, fl, rule)
    stops = D.flown_steps(fl, traces.shape[1])
    for i, o in enumerate(outcomes):
        if (o["damaging"] and not caught(o)) or o["false_passivation"] or o["wrong_lane"] or o["early_passivation"]:
            spent = budget_spent_step(fl.budget[i])
            t_spent = None if spent is None else round(float(spent * dt), 3)
            k, lane = D.first_action(traces[i, :int(stops[i])], rule)  # the replay's action
            rows.append({"seed": o["seed"], "family": family[i], "kind": o["kind"], "damaging": o["damaging"],
                         "onset_s": o["onset_s"], "frequency_hz": o["frequency_hz"], "amplitude": o["amplitude"],
                         "keep_spent_at_s": t_spent,
                         "spent_before_onset": bool(t_spent is not None and o["onset_s"] is not None
                                                    and t_spent <= o["onset_s"]),
                         "detection_time_s": o["detection_time_s"], "wrong_lane": o["wrong_lane"],
                         "false_passivation": o["false_passivation"], "early_passivation": o["early_passivation"],
                         "action_s": None if k < 0 else round(float(D.passivation_time_s(k)), 3),
                         "action_lane": int(lane),
                         "budget_used_at_action": None if k < 0 else round(float(fl.budget[i, k + 1]), 4),
                         **peak_probabilities(traces[i], fl, i, spent),
                         **({"healthy_twin_spent_at_s": twin_spent.get(int(o["seed"]), "not flown")}
                            if o["damaging"] else {})})
    row = D.replay(traces, fl, rule)
    spent_healthy = (fl.lane == 0) & (fl.budget.max(axis=1) >= 1.0)
    keys = ("damaging_detected", "damaging_total", "omf_detected", "omf_total", "false_passivations",
            "healthy_flights", "wrong_lane", "early_passivations")
    damaging = [o for o in outcomes if o["damaging"]]
    twin = {"spends": [], "keeps": [], "not flown": []}  # a twin not flown: it diverged (fly_keep drops it)
    for o in damaging:
        t = twin_spent.get(int(o["seed"]), "not flown")
        twin["not flown" if t == "not flown" else "keeps" if t is None else "spends"].append(o)
    return {"detector": detector, "suite": suite, "rule": card["decision_rule"],
            "replay_row": {k: row[k] for k in keys},
            "damaging_omf_flights": {"flights": len(damaging), "caught": sum(caught(o) for o in damaging),
                                     **{f"healthy_twin_{k}_budget": {"flights": len(twin[k]),
                                                                      "caught": sum(caught(o) for o in twin[k])}
                                        for k in ("spends", "keeps")},
                                     "healthy_twin_not_flown": len(twin["not flown"])},
            "healthy_flights_spent_kept": {"flights": int(spent_healthy.sum()), "by_family": {
                f: int(np.sum(spent_healthy & (np.asarray(family) == f))) for f in sorted(set(family))}},
            "cases": rows}


def suite_analysis_main(argv, prog: str, description: str, add_arguments, compute, lines) -> int:
    """The command line of an analysis of a suite's keep-flights (``train.cases``,
    ``train.lane_residual``): ``--suite``, ``--data``, ``--json`` beside the tool's own arguments
    (``add_arguments(parser)``); the JSON path checked before ``compute(args)`` runs; ``lines(out)``
    printed one per line; a ValueError printed as the one-line error it is, exit status 2."""
    import argparse
    ap = argparse.ArgumentParser(prog=prog, description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(ap)
    ap.add_argument("--suite", required=True, help=" | ".join(SUITES))
    ap.add_argument("--data", metavar="DIR", help="cache of the suite's keep-flights (.npz)")
    ap.add_argument("--json", metavar="FILE", help="everything, as JSON")
    a = ap.parse_args(argv)
    try:
        if a.json:
            check_output_path(a.json, what="--json")
        out = compute(a)
    except ValueError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    for line in lines(out):
        print(json.dumps(line))
    if a.json:
        atomic_write_json(a.json, out, indent=1)
    return 0


def main(argv: list[str] | None = None) -> int:
    return suite_analysis_main(argv, "python -m train.cases", __doc__,
                               lambda ap: ap.add_argument("detector", metavar="DETECTOR"),
                               lambda a: cases(a.detector, a.suite, a.data),
                               lambda out: [out["replay_row"], out["damaging_omf_flights"],
                                            out["healthy_flights_spent_kept"], *out["cases"]])


if __name__ == "__main__":
    sys.exit(main())
