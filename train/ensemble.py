"""``python -m train --algo ensemble --members A,B[,...] --tuning-suites S[,S...] --out DIR``: several
trained detectors as one, their class probabilities averaged, with a decision rule of its own.

Why. A single network is sometimes confidently wrong about the lane: on the tuning flights the
healthy lane's probability of ``cnn_omf_wide`` reaches 0.9 in 28 of 567 OMF flights, although its
rule isolates none of them wrongly there. Networks trained apart (another seed, other data, RL
fine-tuning) are rarely wrong on the same flights, so their mean keeps a wrong lane's probability
down where they disagree (a deep ensemble: Lakshminarayanan et al., NeurIPS 2017).

What it does. Each member is read as data (``monitors.learned.load_nets``; a member that is itself an
ensemble gives its members); the mean of their probabilities is replayed on the tuning keep-flights
(``dev``, ``stress_dev``, ``wide_dev``: never a held-out suite) and the rule is chosen there by
the same selection as every detector's (``train.detector.tune_rule``). The folder holds every
member's weights in one ``detector.npz`` (keys ``member<j>.``), and the card holds what each member's
card says of its origin, the ensemble's and each member's near misses on the tuning flights
(``train.detector.near_misses``), the command and the wall time. The monitor
(``monitors.learned.LearnedMonitor``) runs it like any detector.

``python -m train --algo gated --isolator A[,...] --gate B[,...] --tuning-suites ... --out DIR``: a gated
detector (``monitors.learned.DetectorNets.gated``). The isolator's networks name the lane, the
gate's must agree that some lane has failed: P(lane k) = min(isolator's P(lane k), 1 - gate's
P(keep)). Why: two ensembles trained apart err on different flights. ``cnn_omf_ens`` (the base
channels) is rarely near-sure on a healthy flight but sometimes sure of the wrong lane;
``cnn_omf_valve`` (with the valve-model residual) is rarely sure of the wrong lane but more often
near-sure on a healthy flight. The cap asks each for what it is good at. The rule is chosen as for
an ensemble, on the tuning flights only; the card keeps each member's role and near misses, and
the isolator's and the gate's own.

``python -m train --algo ensemble-search --members A,B,... --size K --tuning-suites ... --json FILE``:
every mean of ``K`` of the members' networks, each with the rule the ensemble tool would choose for it
on the tuning flights, ranked by ``candidate_order`` (each network's trace is computed once, so the
C(n, K) candidates cost one replay of the rule table each). Nothing is written but the table; the
chosen subset is then built with ``--algo ensemble``.
"""
from __future__ import annotations

import itertools
import math
import os
import time

from monitors.learned import DetectorNets, load_nets

from . import detector as D
from .model_io import versions
from .reproduce import combined_recipe
from .supervised import (DEFAULT_TUNING_SUITES, check_detector_outputs, check_tuning_suites, choose_rule,
                         tuning_flights, tuning_tool_main)

MAX_MEMBERS = 16
# what the ensemble's card keeps of each member's card
MEMBER_CARD_KEYS = ("name", "algo", "teacher", "seed", "init", "decision_rule", "wall_time_s", "command", "reproduce",
                    "retuned_from")


def member_list(members, option: str = "--members", least: int = 2) -> list[str]:
    """``members`` (a comma-separated string or a sequence of folders) as a list of ``least`` to
    ``MAX_MEMBERS`` distinct detector folders; ValueError naming ``option`` otherwise."""
    names = [x.strip() for x in members.split(",")] if isinstance(members, str) else list(members or [])
    real = [os.path.realpath(x) for x in names if isinstance(x, str) and x]
    if len(real) != len(names) or not least <= len(names) <= MAX_MEMBERS or len(set(real)) != len(real):
        raise ValueError(f"{option} must be {least} to {MAX_MEMBERS} distinct detector folders, comma-separated, "
                         f"got {names!r}")
    return names


def load_members(members, option: str = "--members", least: int = 2) -> tuple[DetectorNets, list[dict]]:
    """The members' networks as one ``DetectorNets`` and, per network, what its card says of it (a
    gated detector is refused: its networks are not an ensemble's)."""
    nets, cards = [], []
    for path in member_list(members, option, least):
        n, card = load_nets(path, option)
        if n.is_gated:
            raise ValueError(f"{option}: {path!r} is a gated detector; its networks cannot be averaged with others "
                             f"(give its isolator and gate detectors instead)")
        own = {k: card[k] for k in MEMBER_CARD_KEYS if k in card}
        if n.is_ensemble:  # flattened: each of its members, with the card it kept of each
            for m, mc in zip(n.members, DetectorNets.member_origins(card)):
                nets.append(m)
                cards.append({**mc, "path": os.path.abspath(path), "via": card.get("name")})
        else:
            nets.append(n.members[0])
            cards.append({**own, "path": os.path.abspath(path)})
    if len(nets) > MAX_MEMBERS:
        raise ValueError(f"{option}: {len(nets)} networks in all; at most {MAX_MEMBERS}")
    return DetectorNets(nets), cards


def _combine_and_write(nets: DetectorNets, member_cards: list[dict], algo: str, out: str, tuning_suites, data,
                       tune_scale: float, command, log, extra_card=None) -> str:
    """The rule of ``nets`` (an ensemble or a gated detector) chosen on the tuning flights, and its
    folder written: each member's trace computed once, for its own near misses and for the
    combination (``DetectorNets.combine``, the monitor's own). ``extra_card(traces, flights)``: more
    card fields from the member traces."""
    t0 = time.perf_counter()
    log(f"{algo} of {len(nets.members)} networks; decision rule on {' + '.join(tuning_suites)} keep-flights")
    tune_fl = tuning_flights(data, tune_scale, log, tuning_suites)
    traces = []
    for j, (m, c) in enumerate(zip(nets.members, member_cards)):
        traces.append(D.probability_traces(DetectorNets([m]), None, tune_fl))
        c["near_misses_on_tuning_suites"] = D.near_misses(traces[-1], tune_fl)
        log(f"  member {j} ({c.get('name')}): near misses {c['near_misses_on_tuning_suites']}")
    rule, table, chosen = choose_rule(nets.combine(traces), tune_fl, log)
    card = {
        "name": os.path.basename(os.path.normpath(out)), "algo": algo, "teacher": None, "seed": None,
        "data": {"tuning_suites": list(tuning_suites), "tuning_scale": tune_scale, "tuning_flights": len(tune_fl)},
        "rule_on_tuning_suites": chosen,
        **(extra_card(traces, tune_fl) if extra_card else {}),
        "command": command or [],
        **({"reproduce": rec} if (rec := combined_recipe(member_cards, algo, tuning_suites, out, nets.gating))
           else {}),
        "wall_time_s": {"total": round(time.perf_counter() - t0, 1)},
        "versions": versions(),
    }
    D.write_detector(out, nets, None, rule, card, {"rule_table.json": table}, member_cards)
    log(f"wrote {out}/ in {time.perf_counter() - t0:.0f} s")
    return out


def run(members, out: str, tuning_suites=DEFAULT_TUNING_SUITES, data: str | None = None, tune_scale: float = 1.0,
        command: list[str] | None = None, log=print) -> str:
    """Write ``out``: the ensemble of ``members`` with its rule chosen on ``tuning_suites``."""
    nets, member_cards = load_members(members)  # every argument checked before any work
    tuning_suites = check_tuning_suites(tuning_suites)
    check_detector_outputs(out, data)
    return _combine_and_write(nets, member_cards, "ensemble", out, tuning_suites, data, tune_scale, command, log)


def run_gated(isolator, gate, out: str, tuning_suites=DEFAULT_TUNING_SUITES, data: str | None = None,
              tune_scale: float = 1.0, command: list[str] | None = None, log=print) -> str:
    """Write ``out``: the gated detector of ``isolator``'s and ``gate``'s networks (each one detector
    or several, their networks averaged within the role) with its rule chosen on ``tuning_suites``."""
    iso, iso_cards = load_members(isolator, "--isolator", 1)  # every argument checked before any work
    gat, gate_cards = load_members(gate, "--gate", 1)
    shared = {os.path.realpath(p) for p in member_list(isolator, "--isolator", 1)} & {
        os.path.realpath(p) for p in member_list(gate, "--gate", 1)}
    if shared:
        raise ValueError(f"--isolator and --gate must name different detectors; both name {sorted(shared)}")
    if len(iso.members) + len(gat.members) > MAX_MEMBERS:
        raise ValueError(f"--isolator, --gate: {len(iso.members) + len(gat.members)} networks in all; "
                         f"at most {MAX_MEMBERS}")
    tuning_suites = check_tuning_suites(tuning_suites)
    check_detector_outputs(out, data)
    n_iso = len(iso.members)
    gating = {"isolator": list(range(n_iso)), "gate": list(range(n_iso, n_iso + len(gat.members)))}
    nets = DetectorNets(iso.members + gat.members, gating)
    cards = [{**c, "role": "isolator"} for c in iso_cards] + [{**c, "role": "gate"} for c in gate_cards]

    def role_near_misses(traces, fl):  # the isolator's and the gate's own means
        return {"near_misses_by_role_on_tuning_suites": {
            r: D.near_misses(DetectorNets.mean([traces[j] for j in gating[r]]), fl) for r in gating}}

    return _combine_and_write(nets, cards, "gated", out, tuning_suites, data, tune_scale, command, log,
                              role_near_misses)


MAX_SEARCH_CANDIDATES = 200
CANDIDATE_ORDER = ("clean at its rule (no false, early or wrong-lane passivation); the most damaging OMFs caught; the "
                   "fewest wrong-lane near misses at 0.9, then 0.98; the fewest healthy near misses at 0.9, then "
                   "0.98; the most OMFs caught; the lowest median latency")


def candidate_order(row: dict) -> tuple:
    """The sort key of a candidate on the tuning flights, best first (``CANDIDATE_ORDER``)."""
    nm = row["near_misses"]
    clean = row["false_passivations"] == row["early_passivations"] == row["wrong_lane"] == 0
    return (not clean, -row["damaging_detected"], nm["0.9"]["wrong_lane"], nm["0.98"]["wrong_lane"],
            nm["0.9"]["healthy"], nm["0.98"]["healthy"], -row["omf_detected"], row["latency_periods_median"])


def search(members, size: int, tuning_suites=DEFAULT_TUNING_SUITES, data: str | None = None, json_path=None,
           tune_scale: float = 1.0, force: bool = False, log=print) -> list[dict]:
    """Every ``size``-network mean of ``members``' networks, its rule chosen on the tuning flights,
    ranked by ``candidate_order``; written to ``json_path`` (atomically) when given."""
    from evaluate.outputs import atomic_write_json, check_output_path
    nets, cards = load_members(members)  # every argument checked before any work
    n = len(nets.members)
    if not (isinstance(size, int) and not isinstance(size, bool) and 1 <= size <= n):
        raise ValueError(f"--size must be an integer in [1, {n}] (the members' networks), got {size!r}")
    if math.comb(n, size) > MAX_SEARCH_CANDIDATES:
        raise ValueError(f"--size {size} of {n} networks makes {math.comb(n, size)} candidates; at most "
                         f"{MAX_SEARCH_CANDIDATES}")
    tuning_suites = check_tuning_suites(tuning_suites)
    if json_path is not None:
        check_output_path(json_path, force, "--json")
    names = [c.get("name") or f"network{j}" for j, c in enumerate(cards)]
    names = [f"{x}#{j}" if names.count(x) > 1 else x for j, x in enumerate(names)]
    tune_fl = tuning_flights(data, tune_scale, log, tuning_suites)
    traces = [D.probability_traces(DetectorNets([m]), None, tune_fl) for m in nets.members]
    rows = []
    for sub in itertools.combinations(range(n), size):
        rule, _table, chosen = choose_rule(DetectorNets.mean([traces[j] for j in sub]), tune_fl, lambda *a: None)
        rows.append({"networks": [names[j] for j in sub], "paths": [cards[j].get("path") for j in sub],
                     "rule": {"threshold": rule.threshold, "persistence": rule.persistence}, **chosen})
    rows.sort(key=candidate_order)
    for r in rows:
        nm = r["near_misses"]
        log(f"{' + '.join(r['networks'])}: {r['rule']['threshold']:g} x {r['rule']['persistence']}, damaging "
            f"{r['damaging_detected']}/{r['damaging_total']}, OMF {r['omf_detected']}, f/e/w {r['false_passivations']}/"
            f"{r['early_passivations']}/{r['wrong_lane']}, latency {r['latency_periods_median']:.2f}, wrong-lane near "
            f"misses {nm['0.5']['wrong_lane']}/{nm['0.9']['wrong_lane']}/{nm['0.98']['wrong_lane']}, healthy "
            f"{nm['0.5']['healthy']}/{nm['0.9']['healthy']}/{nm['0.98']['healthy']}")
    if json_path is not None:
        atomic_write_json(json_path, {"tuning_suites": list(tuning_suites), "tuning_flights": len(tune_fl),
                                      "size": size, "order": CANDIDATE_ORDER,
                                      "candidates": rows}, indent=1)
    return rows


def main_search(argv: list[str]) -> int:
    def arguments(ap):
        ap.add_argument("--members", required=True, metavar="DETECTOR,DETECTOR[,...]",
                        help="the detector folders whose networks are combined")
        ap.add_argument("--size", required=True, type=int, help="networks per candidate")
        ap.add_argument("--json", metavar="FILE", help="write the ranked candidates as JSON")
        ap.add_argument("--force", action="store_true", help="overwrite --json if it exists")
    return tuning_tool_main(argv, "ensemble-search", __doc__, arguments,
                            lambda a, command: search(a.members, a.size, a.tuning_suites, a.data, a.json,
                                                      force=a.force), out=False)


def main_gated(argv: list[str]) -> int:
    def arguments(ap):
        ap.add_argument("--isolator", required=True, metavar="DETECTOR[,...]",
                        help="the detector folder(s) whose networks' mean names the lane")
        ap.add_argument("--gate", required=True, metavar="DETECTOR[,...]",
                        help="the detector folder(s) whose networks' mean P(OMF) caps each lane's probability")
    return tuning_tool_main(argv, "gated", __doc__, arguments,
                            lambda a, command: run_gated(a.isolator, a.gate, a.out, a.tuning_suites, a.data,
                                                         command=command))


def main(argv: list[str]) -> int:
    return tuning_tool_main(
        argv, "ensemble", __doc__,
        lambda ap: ap.add_argument("--members", required=True, metavar="DETECTOR,DETECTOR[,...]",
                                   help="the detector folders whose networks are averaged (2 to 16 networks in all)"),
        lambda a, command: run(a.members, a.out, a.tuning_suites, a.data, command=command))
