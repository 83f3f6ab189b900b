"""Scoring outcome records: the one definition of a monitor's leaderboard row (docs/benchmark.md).

:class:`Tally` takes outcome records (hydro_env.outcome, labelled ``damaging`` by the flights that
made them) one at a time, so a campaign can stream its shards through it; :func:`leaderboard_row`
is the same for a list. The benchmark, the campaigns' summaries, Ray Tune's trials, the threshold
sweeps, the learned detectors' rule tuning and the training callback all score through here.

The row: damaging OMFs caught (the failed lane passivated before the budget is spent, no wrong
lane), and of them the *saveable* ones (records with ``saveable`` True: the onset oracle, which
passivates the failed lane at the onset, keeps their budget; the others no monitor can save) and
the ones *damaging by their OMF* (records with ``damaging_by_omf`` True: the flight's healthy twin,
its scenario without the OMF, keeps the budget; in the others the loads and the rig's force fight
spend it with or without the OMF), and the ones that are both, *a monitor's to save* (the OMF spends
the budget and a passivation at its onset keeps it), false passivations (and per flight hour), wrong-lane and early passivations, all OMFs
detected, latency in ms and in OMF periods, budget used, the small liquid currents isolated and
the smallest liquid current detected, Wilson 95 % intervals of the rates, and the S-N ``score``:
the mean over flights of 1 - budget used (0 for a wrong-lane or early passivation, and for any
passivation of a healthy flight).
"""
from __future__ import annotations

import math
from array import array
from typing import Iterable, Mapping

import numpy as np

from hydro_env.outcome import latency_periods

SMALL_LIQUID_MA = (0.5, 2.0)  # liquid current failures not damaging but a failing valve's sign


def wilson_interval(k: int, n: int, z: float = 1.959964) -> list:
    """Wilson score interval [lo, hi] of a proportion k / n (95 % by default); [nan, nan] for n = 0."""
    if n <= 0:
        return [math.nan, math.nan]
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return [0.0 if k == 0 else max(0.0, mid - half), 1.0 if k == n else min(1.0, mid + half)]


def _pct(values, q):
    return float(np.percentile(np.asarray(values), q)) if len(values) else math.nan


def isolated(o: Mapping) -> bool:
    """The failed lane passivated after the onset and the healthy one never."""
    return bool(o["detected"] and not o["wrong_lane"])


def caught(o: Mapping) -> bool:
    """A damaging OMF isolated before its budget was spent."""
    return bool(o["damaging"] and isolated(o) and not o["structure_spent"])


def flight_score(o: Mapping) -> float:
    """One flight's share of the S-N score: 1 - budget used, 0 for a wrong-lane or early
    passivation and for any passivation of a healthy flight."""
    if o["kind"] is None:
        return 0.0 if (o["passivated_1"] or o["passivated_2"]) else 1.0
    if o["wrong_lane"] or o["early_passivation"]:
        return 0.0
    return 1.0 - min(o["budget_used"], 1.0)


class Tally:
    """The counts behind a leaderboard row, fed one outcome record at a time (``add``)."""

    def __init__(self):
        self.n = self.n_omf = self.n_healthy = self.damaging = self.caught = self.detected = 0
        self.false = self.early = self.wrong = self.small = self.small_ok = 0
        self.saveable = self.saveable_caught = self.by_omf = self.by_omf_caught = self.both = self.both_caught = 0
        self.healthy_s = 0.0
        self.liquid_min = math.inf
        self.per_flight, self.lat_s, self.lat_periods, self.budget = array("d"), array("d"), array("d"), array("d")

    def add(self, o: Mapping) -> "Tally":
        self.n += 1
        self.per_flight.append(flight_score(o))
        if o["kind"] is None:
            self.n_healthy += 1
            self.healthy_s += o["flight_s"]
            self.false += bool(o["false_passivation"])
            return self
        self.n_omf += 1
        self.damaging += bool(o["damaging"])
        self.caught += caught(o)
        if o.get("saveable"):
            self.saveable += 1
            self.saveable_caught += caught(o)
        if o.get("damaging_by_omf"):
            self.by_omf += 1
            self.by_omf_caught += caught(o)
            if o.get("saveable"):
                self.both += 1
                self.both_caught += caught(o)
        if o["detected"]:
            self.detected += 1
            self.lat_s.append(o["detection_time_s"] - o["onset_s"])
            if o["kind"] != "spring_rupture":
                self.lat_periods.append(latency_periods(o))
        self.budget.append(o["budget_used"])
        if o["kind"] == "electrical_liquid":
            ok = isolated(o)
            if SMALL_LIQUID_MA[0] <= o["amplitude"] <= SMALL_LIQUID_MA[1]:
                self.small += 1
                self.small_ok += ok
            if ok:
                self.liquid_min = min(self.liquid_min, o["amplitude"])
        self.early += bool(o["early_passivation"])
        self.wrong += bool(o["wrong_lane"])
        return self

    def add_all(self, outcomes: Iterable[Mapping]) -> "Tally":
        for o in outcomes:
            self.add(o)
        return self

    def row(self) -> dict:
        """The leaderboard row (module doc); ``*_ci95`` are Wilson 95 % intervals of the rate beside them."""
        hours = self.healthy_s / 3600.0
        return {
            "n_flights": self.n,
            "damaging_detected": self.caught, "damaging_total": self.damaging,
            "damaging_detected_ci95": wilson_interval(self.caught, self.damaging),
            "saveable_damaging_detected": self.saveable_caught, "saveable_damaging_total": self.saveable,
            "saveable_damaging_detected_ci95": wilson_interval(self.saveable_caught, self.saveable),
            "damaging_by_omf_detected": self.by_omf_caught, "damaging_by_omf_total": self.by_omf,
            "damaging_by_omf_detected_ci95": wilson_interval(self.by_omf_caught, self.by_omf),
            "saveable_by_omf_detected": self.both_caught, "saveable_by_omf_total": self.both,
            "saveable_by_omf_detected_ci95": wilson_interval(self.both_caught, self.both),
            "false_passivation_ci95": wilson_interval(self.false, self.n_healthy),
            "wrong_lane_ci95": wilson_interval(self.wrong, self.n_omf),
            "small_liquid_isolated": self.small_ok, "small_liquid_total": self.small,
            "small_liquid_isolated_ci95": wilson_interval(self.small_ok, self.small),
            "liquid_min_detected_ma": float(self.liquid_min) if math.isfinite(self.liquid_min) else math.nan,
            "omf_detected": self.detected, "omf_total": self.n_omf,
            "false_passivations": self.false, "healthy_flights": self.n_healthy,
            "false_passivations_per_flight_hour": self.false / hours if hours > 0 else math.nan,
            "early_passivations": self.early, "wrong_lane": self.wrong,
            "latency_ms_median": 1e3 * _pct(self.lat_s, 50), "latency_ms_p95": 1e3 * _pct(self.lat_s, 95),
            "latency_periods_median": _pct(self.lat_periods, 50), "latency_periods_p95": _pct(self.lat_periods, 95),
            "budget_used_median": _pct(self.budget, 50), "budget_used_p95": _pct(self.budget, 95),
            "budget_used_max": float(max(self.budget)) if len(self.budget) else math.nan,
            "score": float(np.mean(self.per_flight)) if len(self.per_flight) else math.nan,
        }


def leaderboard_row(outcomes: Iterable[Mapping]) -> dict:
    """The leaderboard row of one monitor's outcome records (module doc)."""
    return Tally().add_all(outcomes).row()


def leaderboard(outcomes: list[dict]) -> list[dict]:
    """One row per ``monitor`` label of ``outcomes``, best score first."""
    rows = [{"monitor": m, **leaderboard_row(o for o in outcomes if o["monitor"] == m)}
            for m in dict.fromkeys(o["monitor"] for o in outcomes)]
    return sorted(rows, key=lambda r: -r["score"])


def format_leaderboard(rows: list[dict]) -> str:
    wn = max([16] + [len(r["monitor"]) for r in rows])
    head = (f"{'monitor':<{wn}} {'score':>6} {'damaging':>9} {'saveable':>9} {'all OMF':>8} {'false/h':>8} {'wrong':>5} "
            f"{'lat ms':>7} {'lat per':>7} {'budget max':>10}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['monitor']:<{wn}} {r['score']:6.3f} {r['damaging_detected']:>4}/{r['damaging_total']:<4} "
                     f"{r['saveable_damaging_detected']:>4}/{r['saveable_damaging_total']:<4} "
                     f"{r['omf_detected']:>3}/{r['omf_total']:<4} {r['false_passivations_per_flight_hour']:8.2f} "
                     f"{r['wrong_lane']:>5} {r['latency_ms_median']:7.0f} {r['latency_periods_median']:7.2f} "
                     f"{r['budget_used_max']:10.3f}")
    return "\n".join(lines)
