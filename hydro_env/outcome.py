"""What a flight's passivations mean: the one definition of an outcome (docs/benchmark.md).

Everything that judges a passivation calls this module: the env's reward (a passivation of a
healthy lane), the benchmark and the campaigns (the outcome record of a finished flight), and the
replays that tune a monitor or a learned detector's decision rule on recorded keep flights.

A passivation of lane ``lane`` at time ``t`` is, for a flight whose OMF is on ``omf_lane`` (0: a
healthy flight) from ``onset_s``:

* a **detection**: the failed lane, at or after the onset;
* an **early passivation**: the failed lane, before the onset (it was healthy then);
* a **wrong-lane isolation**: the other lane of an OMF flight (the failed actuator fights on alone);
* a **false passivation**: any lane of a healthy flight.

The outcome record of a flight (:data:`OUTCOME_FIELDS`) is made from its first passivation time of
each lane, its fatigue budget used and its length; ``damaging`` (the OMF spends the budget when
nobody passivates) comes from the flight's keep reference and is added by whoever flew it.
"""
from __future__ import annotations

import math

DETECTION, EARLY, WRONG_LANE, FALSE_PASSIVATION = "detection", "early", "wrong_lane", "false_passivation"

OUTCOME_FIELDS = (  # name, type, meaning; None where it does not apply (a healthy flight, no passivation)
    ("seed", int, "scenario seed"),
    ("kind", str, "OMF kind (None: healthy flight)"),
    ("lane", int, "failed lane, 1 or 2"),
    ("onset_s", float, "OMF onset time"),
    ("frequency_hz", float, "OMF frequency"),
    ("amplitude", float, "OMF amplitude (mA or in, by kind)"),
    ("flight_s", float, "flight time flown"),
    ("budget_used", float, "fatigue budget used at the end (worst rupture point / exposure budget)"),
    ("passivated_1", bool, "actuator 1 passivated during the flight"),
    ("passivated_2", bool, "actuator 2 passivated during the flight"),
    ("detected", bool, "the failed lane passivated at or after the onset"),
    ("detection_time_s", float, "time of that passivation"),
    ("wrong_lane", bool, "the healthy lane of an OMF flight passivated"),
    ("false_passivation", bool, "a lane of a healthy flight passivated"),
    ("early_passivation", bool, "the failed lane passivated before the onset"),
    ("structure_spent", bool, "budget_used >= 1: the fatigue budget was spent"),
)
OUTCOME_KEYS = tuple(k for k, _t, _m in OUTCOME_FIELDS)


def passivation_verdict(omf_lane: int, onset_s: float, lane: int, t: float) -> str:
    """What passivating ``lane`` (1 or 2) at ``t`` is on a flight with its OMF on ``omf_lane`` from
    ``onset_s`` (``omf_lane`` 0: healthy): DETECTION, EARLY, WRONG_LANE or FALSE_PASSIVATION."""
    if omf_lane == 0:
        return FALSE_PASSIVATION
    if lane != omf_lane:
        return WRONG_LANE
    return DETECTION if t >= onset_s else EARLY


def flight_outcome(seed: int, omf_kind: str | None, omf_lane: int, onset_s: float, frequency_hz: float,
                   amplitude: float, passivated_at: tuple, budget_used: float, flight_s: float) -> dict:
    """The outcome record (:data:`OUTCOME_FIELDS`) of a finished flight: ``passivated_at`` holds each
    lane's first passivation time (None: never passivated); ``omf_kind`` None for a healthy flight."""
    healthy = omf_kind is None
    verdicts = [None if t is None else passivation_verdict(0 if healthy else omf_lane, onset_s, k + 1, t)
                for k, t in enumerate(passivated_at)]
    failed = None if healthy else verdicts[omf_lane - 1]
    return {
        "seed": int(seed), "kind": omf_kind, "lane": None if healthy else int(omf_lane),
        "onset_s": None if healthy else float(onset_s), "frequency_hz": None if healthy else float(frequency_hz),
        "amplitude": None if healthy else float(amplitude),
        "flight_s": float(flight_s), "budget_used": float(budget_used),
        "passivated_1": passivated_at[0] is not None, "passivated_2": passivated_at[1] is not None,
        "detected": failed == DETECTION,
        "detection_time_s": float(passivated_at[omf_lane - 1]) if failed == DETECTION else None,
        "wrong_lane": WRONG_LANE in verdicts, "false_passivation": FALSE_PASSIVATION in verdicts,
        "early_passivation": failed == EARLY, "structure_spent": bool(budget_used >= 1.0),
    }


def latency_periods(o: dict) -> float:
    """A detected OMF's latency in periods of its frequency (nan for a spring rupture, which
    self-excites at its own frequency, and for an undetected flight)."""
    if not o["detected"] or o["kind"] == "spring_rupture":
        return math.nan
    return (o["detection_time_s"] - o["onset_s"]) * o["frequency_hz"]
