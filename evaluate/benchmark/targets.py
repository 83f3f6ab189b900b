"""``python -m evaluate targets DETECTOR``: a learned detector's recorded evaluations against the
targets of the learned-monitor issue, suite by suite and pooled over its fresh stress draws.

Why. A detector's card holds its held-out rows (``eval.json``: the benchmark's leaderboard rows,
fusion's beside them, flown in the runs its docs give). Whether those rows meet the targets, and what
the rates are over several draws, was worked out by hand in the docs; this reads the rows and says it,
so the tables in docs/learned_monitors.md come from a command anyone can run. Nothing is flown here.

The rows. Every ``eval.json`` in the records folder (by default the detector's parent, ``policies/``)
is read, since a detector's row on a suite may have been flown in another card's run. Rows of one
monitor on one suite (name and hash) found in several files must agree (counts exactly, rates to
1e-9 relative: the runs are deterministic); the one with the most fields is used. Fusion's row on
the same suite is the reference for the score.

Which suites are judged. The issue measures its targets on ``test``, the large suite and the stress
suite, the smallest liquid current on ``sweep``, and the score on every suite. Here: ``test`` and
``large`` on every target but the sweep's; the detector's *fresh stress draws*, named in its
``eval.json`` (``fresh_stress_draws``: the stress suites no choice of the detector, nor of the
networks in it, was made after), on the same, and they alone are pooled; ``sweep`` on the smallest
liquid current and the score. Rows of other suites (stress draws that are not fresh, suites past the
stress design, ``wide*``) are shown and not judged.

The targets (TARGETS; the issue's text):
- ``wrong_lane``: no wrong-lane isolation on any suite;
- ``false_passivations``: none on a stress draw of at least 1,000 healthy flights whose Wilson 95 %
  upper bound is under 0.3 %, and none on ``test`` and ``large``;
- ``every_damaging``: every damaging OMF passivated on the right lane before its budget is spent
  (the saveable, damaging-by-its-OMF and both counts beside it, for reading, not for the verdict);
- ``latency``: median latency at most 1 OMF period;
- ``small_liquid``: at least 90 % of the liquid electrical OMFs of 0.5-2 mA isolated;
- ``sweep_liquid``: the smallest liquid current detected on ``sweep`` at most 0.3 mA;
- ``score``: strictly above fusion's on the same suite;
- ``training_time``: the card's recipe timed from scratch (``reproduce.wall_time_s.total``) in at
  most 60 min.
"""
from __future__ import annotations

import glob
import json
import math
import os

from .scoring import wilson_interval

TARGETS = {
    "wrong_lane": "0 wrong-lane isolations",
    "false_passivations": "0 false passivations: on each stress draw >= 1,000 healthy flights, 95 % upper bound "
                          "< 0.3 %; on test and large",
    "every_damaging": "every damaging OMF passivated on the right lane before its budget is spent",
    "latency": "median latency <= 1 period",
    "small_liquid": ">= 90 % of liquid OMFs of 0.5-2 mA isolated",
    "sweep_liquid": "smallest liquid current detected on sweep <= 0.3 mA",
    "score": "score strictly above fusion's",
    "training_time": "trained from scratch in <= 60 min (the card's command)",
}
STRESS_MIN_HEALTHY = 1000
STRESS_FP_UPPER_BOUND = 0.003
LATENCY_MAX_PERIODS = 1.0
SMALL_LIQUID_MIN_SHARE = 0.9
SWEEP_LIQUID_MAX_MA = 0.3
TRAINING_MAX_S = 3600.0
ZERO_FP_SUITES = ("test", "large")
COUNT_FIELDS = ("n_flights", "damaging_detected", "damaging_total", "saveable_damaging_detected",
                "saveable_damaging_total", "omf_detected", "omf_total", "false_passivations", "healthy_flights",
                "early_passivations", "wrong_lane", "small_liquid_isolated", "small_liquid_total",
                "damaging_by_omf_detected", "damaging_by_omf_total", "saveable_by_omf_detected",
                "saveable_by_omf_total")


def _suite_entries(doc):
    """(suite, hash, row) of every row in an eval.json document, at any depth of its dicts."""
    if not isinstance(doc, dict):
        return
    suites = doc.get("suites")
    if isinstance(suites, dict):
        for name, s in suites.items():
            if isinstance(s, dict) and isinstance(s.get("results"), list):
                for row in s["results"]:
                    yield name, s.get("suite_hash"), row
    for k, v in doc.items():
        if k != "suites" and isinstance(v, dict):
            yield from _suite_entries(v)


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def recorded_rows(records_dir: str) -> dict:
    """{(suite, hash): {monitor: row}} from every ``*/eval.json`` in ``records_dir``; ValueError when
    two files disagree on one monitor's row of one suite (a count differs, or a rate by more than 1e-9)."""
    paths = sorted(glob.glob(os.path.join(records_dir, "*", "eval.json")))
    if not paths:
        raise ValueError(f"--records {records_dir!r}: no */eval.json in it")
    out, seen_in = {}, {}
    for path in paths:
        with open(path) as fh:
            doc = json.load(fh)
        for suite, h, row in _suite_entries(doc):
            if not isinstance(row, dict) or "monitor" not in row:
                continue
            key, mon = (suite, h), row["monitor"]
            old = out.setdefault(key, {}).get(mon)
            if old is not None:
                bad = [f for f in set(old) & set(row) if not _same(old[f], row[f])]
                if bad:
                    raise ValueError(f"{path} and {seen_in[key, mon]} disagree on {mon}'s row of {suite} "
                                     f"({h}): {sorted(bad)}")
                if len(row) <= len(old):
                    continue
            out[key][mon] = row
            seen_in[key, mon] = path
    return out


def _detector_monitor(name: str, monitors) -> str | None:
    """The monitor spec of detector ``name`` among ``monitors`` (``policy:.../name``)."""
    for m in monitors:
        if m.startswith("policy:") and os.path.basename(os.path.normpath(m[len("policy:"):])) == name:
            return m
    return None


def _verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("met" if ok else "NOT MET")


def _rate(k: int, n: int) -> dict:
    return {"k": int(k), "n": int(n), "ci95": wilson_interval(int(k), int(n))}


SWEEP_TARGETS = ("sweep_liquid", "score")


def judged_targets(suite: str, fresh: bool) -> tuple[str, ...]:
    """The targets judged on ``suite`` (see the module's docstring); () for a suite shown only."""
    flight_targets = tuple(t for t in TARGETS if t not in ("sweep_liquid", "training_time"))
    if suite in ZERO_FP_SUITES or (fresh and is_stress(suite)):
        return flight_targets
    return SWEEP_TARGETS if suite == "sweep" else ()


def is_stress(suite: str) -> bool:
    """A held-out stress suite (not the tuning suite ``stress_dev``)."""
    return suite.startswith("stress") and suite != "stress_dev"


def suite_targets(suite: str, row: dict, fusion: dict | None, judged=None) -> dict:
    """The targets of one suite's row: {target: {"ok": True | False | None, "value": ...}}; ``ok`` None
    where the target is not judged on that suite (``judged``: the names judged, default all) or a field
    it needs is not in the row."""
    stress = is_stress(suite)
    fp, healthy = row["false_passivations"], row["healthy_flights"]
    judged = TARGETS if judged is None else judged
    res = {}

    def put(name, ok, value):
        res[name] = {"ok": ok if name in judged else None, "value": value}

    put("wrong_lane", row["wrong_lane"] == 0, _rate(row["wrong_lane"], row["omf_total"]))
    fp_rate = _rate(fp, healthy)
    if stress:
        put("false_passivations", fp == 0 and healthy >= STRESS_MIN_HEALTHY
            and fp_rate["ci95"][1] < STRESS_FP_UPPER_BOUND, fp_rate)
    else:
        put("false_passivations", (fp == 0) if suite in ZERO_FP_SUITES else None, fp_rate)
    counts = {"damaging": _rate(row["damaging_detected"], row["damaging_total"]),
              "saveable": _rate(row["saveable_damaging_detected"], row["saveable_damaging_total"])}
    for part, f in (("damaging_by_omf", "damaging_by_omf"), ("saveable_by_omf", "saveable_by_omf")):
        if f + "_total" in row:
            counts[part] = _rate(row[f + "_detected"], row[f + "_total"])
    put("every_damaging", row["damaging_detected"] == row["damaging_total"] if row["damaging_total"] else None, counts)
    lat = row.get("latency_periods_median")
    lat_ok = None if lat is None or not math.isfinite(lat) else lat <= LATENCY_MAX_PERIODS
    put("latency", lat_ok, lat)
    sl_k, sl_n = row.get("small_liquid_isolated", 0), row.get("small_liquid_total", 0)
    put("small_liquid", sl_k >= SMALL_LIQUID_MIN_SHARE * sl_n if sl_n else None, _rate(sl_k, sl_n))
    if suite == "sweep":
        ma = row.get("liquid_min_detected_ma")
        put("sweep_liquid", None if ma is None or not math.isfinite(ma) else ma <= SWEEP_LIQUID_MAX_MA + 1e-9, ma)
    put("score", None if fusion is None else row["score"] > fusion["score"],
        {"score": row["score"], "fusion": None if fusion is None else fusion["score"]})
    return res


def targets_report(detector: str, records_dir: str | None = None) -> dict:
    """The detector folder ``detector``'s recorded rows against TARGETS (see the module's docstring)."""
    card_path, eval_path = os.path.join(detector, "detector.json"), os.path.join(detector, "eval.json")
    for p in (card_path, eval_path):
        if not os.path.isfile(p):
            raise ValueError(f"DETECTOR {detector!r}: no {os.path.basename(p)} in it (a learned detector folder "
                             f"with its recorded evaluations, e.g. policies/cnn_omf_six18k)")
    with open(card_path) as fh:
        card = json.load(fh)
    with open(eval_path) as fh:
        own = json.load(fh)
    name = os.path.basename(os.path.normpath(detector))
    records_dir = records_dir or os.path.dirname(os.path.abspath(os.path.normpath(detector)))
    rows = recorded_rows(records_dir)
    fresh = own.get("fresh_stress_draws")
    if not isinstance(fresh, list) or not all(isinstance(s, str) for s in fresh):
        raise ValueError(f"{eval_path}: 'fresh_stress_draws' must list the stress suites no choice of "
                         f"{name} was made after, got {fresh!r}")
    suites, pooled = [], {"false_passivations": [0, 0], "wrong_lane": [0, 0], "damaging_by_omf": [0, 0],
                          "damaging": [0, 0], "saveable": [0, 0]}
    for (suite, h), by_monitor in rows.items():
        mon = _detector_monitor(name, by_monitor)
        if mon is None:
            continue
        row = by_monitor[mon]
        judged = judged_targets(suite, suite in fresh)
        entry = {"suite": suite, "suite_hash": h, "monitor": mon, "fresh": suite in fresh, "judged": list(judged),
                 "targets": suite_targets(suite, row, by_monitor.get("fusion"), judged)}
        suites.append(entry)
        if suite in fresh:
            for part, (k, n) in (("false_passivations", ("false_passivations", "healthy_flights")),
                                 ("wrong_lane", ("wrong_lane", "omf_total")),
                                 ("damaging", ("damaging_detected", "damaging_total")),
                                 ("saveable", ("saveable_damaging_detected", "saveable_damaging_total")),
                                 ("damaging_by_omf", ("damaging_by_omf_detected", "damaging_by_omf_total"))):
                if n in row:
                    pooled[part][0] += row[k]
                    pooled[part][1] += row[n]
    missing = sorted(set(fresh) - {e["suite"] for e in suites})
    if missing:
        raise ValueError(f"{eval_path}: fresh_stress_draws {missing} have no row of {name} in {records_dir}")
    order = {"test": 0, "large": 1, "sweep": 2}
    suites.sort(key=lambda e: (not e["fresh"], order.get(e["suite"], 3), e["suite"]))
    t = ((card.get("reproduce") or {}).get("wall_time_s") or {}).get("total")
    training = {"ok": None if t is None else t <= TRAINING_MAX_S, "value": t}
    overall = {}
    for target in TARGETS:
        if target == "training_time":
            overall[target] = training["ok"]
            continue
        oks = [e["targets"][target]["ok"] for e in suites if target in e["targets"]]
        oks = [o for o in oks if o is not None]
        overall[target] = None if not oks else all(oks)
    shown = os.path.relpath(records_dir)
    return {"detector": name, "records": shown if not shown.startswith("..") else os.path.abspath(records_dir), "fresh_stress_draws": list(fresh),
            "suites": suites, "pooled_fresh": {k: _rate(*v) for k, v in pooled.items()},
            "training_time_s": training, "overall": overall, "targets": TARGETS}


def _pct(rate: dict) -> str:
    lo, hi = rate["ci95"]
    if rate["n"] == 0:
        return "-"
    return f"{rate['k']}/{rate['n']} [{100 * lo:.3f} %, {100 * hi:.3f} %]"


def format_report(rep: dict) -> str:
    """The report as text: one line a suite, the pooled rates, each target's verdict."""
    lines = [f"{rep['detector']}: recorded rows in {rep['records']}; fresh stress draws: "
             f"{', '.join(rep['fresh_stress_draws'])} (* below)",
             f"{'suite':<10} {'score (fusion)':>15} {'damaging':>9} {'saveable':>9} {'by OMF':>9} {'false':>10} "
             f"{'wrong':>6} {'latency':>8} {'liquid':>8} {'min mA':>7}  targets not met"]
    for e in rep["suites"]:
        t = e["targets"]
        d = t["every_damaging"]["value"]
        frac = (lambda r: f"{r['k']}/{r['n']}" if r else "-")
        sc = t["score"]["value"]
        fus = "-" if sc["fusion"] is None else f"{sc['fusion']:.3f}"
        lat = t["latency"]["value"]
        ma = t.get("sweep_liquid", {}).get("value")
        bad = [k for k, v in t.items() if v["ok"] is False]
        note = "shown, not judged" if not e["judged"] else (", ".join(bad) or "none")
        lines.append(f"{e['suite'] + ('*' if e['fresh'] else ''):<10} {sc['score']:>6.3f} ({fus:>6}) "
                     f"{frac(d['damaging']):>9} {frac(d['saveable']):>9} {frac(d.get('damaging_by_omf')):>9} "
                     f"{frac(t['false_passivations']['value']):>10} {t['wrong_lane']['value']['k']:>6} "
                     f"{'-' if lat is None else f'{lat:.2f}':>8} {frac(t['small_liquid']['value']):>8} "
                     f"{'-' if ma is None else f'{ma:.2f}':>7}  {note}")
    p = rep["pooled_fresh"]
    lines += ["pooled over the fresh stress draws (Wilson 95 %):",
              f"  false passivations / healthy flights   {_pct(p['false_passivations'])}",
              f"  wrong lanes / OMF flights              {_pct(p['wrong_lane'])}",
              f"  damaging OMFs caught                   {_pct(p['damaging'])}",
              f"  saveable damaging OMFs caught          {_pct(p['saveable'])}",
              f"  damaging by their OMF caught           {_pct(p['damaging_by_omf'])}"]
    t = rep["training_time_s"]["value"]
    lines.append(f"training time recorded in the card: {'-' if t is None else f'{t / 60:.1f} min'}")
    lines.append("targets (over the judged suites):")
    for k, text in rep["targets"].items():
        lines.append(f"  {_verdict(rep['overall'][k]):<8} {text}")
    return "\n".join(lines)


def main(detector: str, records_dir: str | None = None, json_path: str | None = None, force: bool = False) -> int:
    """The command: the report printed, and written to ``json_path`` (checked before anything is read)."""
    from ..outputs import atomic_write_json, check_output_path
    if json_path:
        check_output_path(json_path, force, "--json")
    rep = targets_report(detector, records_dir)
    print(format_report(rep))
    if json_path:
        atomic_write_json(json_path, rep)
    return 0
