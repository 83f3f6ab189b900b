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
stress design, ``wide*``) are shown and judged on the score alone.

The targets (TARGETS; the issue's text):
- ``wrong_lane``: no wrong-lane isolation;
- ``false_passivations``: none on a fresh stress draw of at least 1,000 healthy flights whose Wilson
  95 % interval (two-sided, as every interval of the benchmark) ends under 0.3 %, and none on ``test``
  and ``large``. The two-sided bound is the stricter reading: with no false passivation it needs
  1,277 healthy flights (so it implies the 1,000), where a one-sided 95 % bound (about 3/n) needs
  about 1,000;
- ``every_damaging``: every damaging OMF passivated on the right lane before its budget is spent
  (the saveable, damaging-by-its-OMF and both counts beside it, for reading, not for the verdict);
- ``latency``: median latency at most 1 OMF period;
- ``small_liquid``: at least 90 % of the liquid electrical OMFs of 0.5-2 mA isolated;
- ``sweep_liquid``: the smallest liquid current detected on ``sweep`` at most 0.3 mA;
- ``score``: strictly above fusion's on the same suite, on every suite with a fusion row;
- ``training_time``: the card's recipe timed from scratch (``reproduce.wall_time_s.total``) in at
  most 60 min.

A verdict is "met" when the target holds on every suite it is judged on, "NOT MET" when it fails on
one, and "n/a" when a suite it is judged on lacks a field it needs (a row of an older benchmark) and
it fails on none.
"""
from __future__ import annotations

import glob
import json
import math
import os
import textwrap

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
RATES = {  # each pooled rate of the report: (count, out of), fields of a leaderboard row
    "false_passivations": ("false_passivations", "healthy_flights"),
    "wrong_lane": ("wrong_lane", "omf_total"),
    "early_passivations": ("early_passivations", "omf_total"),
    "damaging": ("damaging_detected", "damaging_total"),
    "saveable": ("saveable_damaging_detected", "saveable_damaging_total"),
    "damaging_by_omf": ("damaging_by_omf_detected", "damaging_by_omf_total"),
    "saveable_by_omf": ("saveable_by_omf_detected", "saveable_by_omf_total"),
}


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
        if isinstance(m, str) and m.startswith("policy:") and os.path.basename(os.path.normpath(m[len("policy:"):])) == name:
            return m
    return None


def _verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("met" if ok else "NOT MET")


def _rate(k: int, n: int) -> dict:
    return {"k": int(k), "n": int(n), "ci95": wilson_interval(int(k), int(n))}


def _counts_rate(row: dict, k: str, n: str) -> dict | None:
    """The rate ``row[k]`` of ``row[n]``, None when the row (an older benchmark's) lacks either count."""
    ok = all(isinstance(row.get(f), int) and not isinstance(row.get(f), bool) for f in (k, n))
    return _rate(row[k], row[n]) if ok else None


def _row_rate(row: dict, part: str) -> dict | None:
    """The rate RATES[part] of one row, None when the row lacks it."""
    return _counts_rate(row, *RATES[part])


REQUIRED_SUITES = ("test", "large", "sweep")


def judged_targets(suite: str, fresh: bool, has_fusion: bool = True) -> tuple[str, ...]:
    """The targets judged on ``suite`` (see the module's docstring): every flight target on ``test``,
    ``large`` and the fresh stress draws, the smallest liquid on ``sweep``, the score wherever
    fusion's row is there to compare; () for a suite shown only."""
    flight_targets = tuple(t for t in TARGETS if t not in ("sweep_liquid", "training_time", "score"))
    judged = ()
    if suite in ZERO_FP_SUITES or (fresh and is_stress(suite)):
        judged = flight_targets
    elif suite == "sweep":
        judged = ("sweep_liquid",)
    return judged + (("score",) if has_fusion else ())


def is_stress(suite: str) -> bool:
    """A held-out stress suite (not the tuning suite ``stress_dev``)."""
    return suite.startswith("stress") and suite != "stress_dev"


def suite_targets(suite: str, row: dict, fusion: dict | None, judged=None) -> dict:
    """The targets of one suite's row: {target: {"ok": True | False | None, "value": ...}}; ``ok`` None
    where the target is not judged on that suite (``judged``: the names judged, default all), and for a
    judged target whose field is not in the row (then ``"missing": True``)."""
    judged = TARGETS if judged is None else judged
    res = {}

    def number(f):  # (value, known): a rate of the row; NaN or null where nothing was detected (known,
        v = row.get(f)  # and no value); absent from an older row (not known)
        finite = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        return (v if finite else None), (f in row)

    def put(name, ok, value, needs=True):
        res[name] = {"ok": ok if name in judged and needs else None, "value": value}
        if name in judged and not needs:
            res[name]["missing"] = True

    wl = _row_rate(row, "wrong_lane")
    put("wrong_lane", wl is not None and wl["k"] == 0, wl, wl is not None)
    fp = _row_rate(row, "false_passivations")
    fp_ok = None
    if fp is not None:
        fp_ok = fp["k"] == 0 and (not is_stress(suite) or (fp["n"] >= STRESS_MIN_HEALTHY
                                                            and fp["ci95"][1] < STRESS_FP_UPPER_BOUND))
    put("false_passivations", fp_ok, fp, fp is not None)
    counts = {part: _row_rate(row, part) for part in ("damaging", "saveable", "damaging_by_omf", "saveable_by_omf")}
    dmg = counts["damaging"]
    put("every_damaging", dmg is not None and dmg["k"] == dmg["n"], counts, dmg is not None)
    lat, known = number("latency_periods_median")  # none detected: no latency to meet the target with
    put("latency", lat is not None and lat <= LATENCY_MAX_PERIODS, lat, known)
    sl = _counts_rate(row, "small_liquid_isolated", "small_liquid_total")
    put("small_liquid", sl is not None and sl["k"] >= SMALL_LIQUID_MIN_SHARE * sl["n"], sl, sl is not None)
    if sl is not None and sl["n"] == 0:  # no such flight on the suite: nothing to judge, nothing missing
        res["small_liquid"]["ok"] = None
    ma, known = number("liquid_min_detected_ma")  # no liquid current detected: not met
    put("sweep_liquid", ma is not None and ma <= SWEEP_LIQUID_MAX_MA + 1e-9, ma, known)
    sc, _ = number("score")
    fs = None if fusion is None else fusion.get("score")
    fs = fs if isinstance(fs, (int, float)) and math.isfinite(fs) else None
    put("score", sc is not None and fs is not None and sc > fs, {"score": sc, "fusion": fs},
        sc is not None and fs is not None)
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
    name = os.path.basename(os.path.abspath(os.path.normpath(detector)))
    records_dir = records_dir or os.path.dirname(os.path.abspath(os.path.normpath(detector)))
    rows = recorded_rows(records_dir)
    fresh = own.get("fresh_stress_draws")
    if (not isinstance(fresh, list) or not fresh or not all(isinstance(x, str) and is_stress(x) for x in fresh)
            or len(set(fresh)) != len(fresh)):
        raise ValueError(f"{eval_path}: 'fresh_stress_draws' must list, once each, the held-out stress suites "
                         f"no choice of {name} was made after (at least one), got {fresh!r}")
    suites = []
    for (suite, h), by_monitor in rows.items():
        mon = _detector_monitor(name, by_monitor)
        if mon is None:
            continue
        row, fusion = by_monitor[mon], by_monitor.get("fusion")
        judged = judged_targets(suite, suite in fresh, fusion is not None)
        suites.append({"suite": suite, "suite_hash": h, "monitor": mon, "fresh": suite in fresh,
                       "judged": list(judged), "early_passivations": row.get("early_passivations"), "row": row,
                       "targets": suite_targets(suite, row, fusion, judged)})
    names = [e["suite"] for e in suites]
    twice = sorted({x for x in names if names.count(x) > 1 and x in set(fresh) | set(REQUIRED_SUITES)})
    if twice:
        raise ValueError(f"{records_dir}: {name} has rows of {twice} under more than one suite hash (the suite "
                         f"changed between runs); fly it again on the suite as it is")
    missing = sorted(set(fresh) - set(names))
    if missing:
        raise ValueError(f"{eval_path}: fresh_stress_draws {missing} have no row of {name} in {records_dir}")
    missing = [x for x in REQUIRED_SUITES if x not in names]
    if missing:
        raise ValueError(f"{records_dir}: no row of {name} on {missing}: the targets are measured on "
                         f"{list(REQUIRED_SUITES)} and its fresh stress draws")
    pooled = {}
    for part in RATES:
        over = [e for e in suites if e["fresh"] and _row_rate(e["row"], part) is not None]
        k, n = RATES[part]
        pooled[part] = {**_rate(sum(e["row"][k] for e in over), sum(e["row"][n] for e in over)),
                        "draws": sorted(e["suite"] for e in over)}
    for e in suites:
        del e["row"]
    order = {"test": 0, "large": 1, "sweep": 2}
    suites.sort(key=lambda e: (not e["fresh"], order.get(e["suite"], 3), e["suite"]))
    t = ((card.get("reproduce") or {}).get("wall_time_s") or {}).get("total")
    training = {"ok": None if t is None else t <= TRAINING_MAX_S, "value": t}
    overall, judged_on = {"training_time": training["ok"]}, {"training_time": ["the card"]}
    for target in TARGETS:
        if target == "training_time":
            continue
        on = [e for e in suites if target in e["judged"]]
        oks = [e["targets"][target]["ok"] for e in on]
        lacking = any(e["targets"][target].get("missing") for e in on)
        overall[target] = False if False in oks else (None if lacking or True not in oks else True)
        judged_on[target] = [e["suite"] for e in on]
    shown = os.path.relpath(records_dir)
    return {"detector": name, "records": shown if not shown.startswith("..") else os.path.abspath(records_dir), "fresh_stress_draws": list(fresh),
            "suites": suites, "pooled_fresh": pooled, "training_time_s": training, "overall": overall,
            "judged_on": judged_on, "targets": TARGETS}


def _pct(rate: dict) -> str:
    lo, hi = rate["ci95"]
    if rate["n"] == 0:
        return "-"
    return f"{rate['k']}/{rate['n']} [{100 * lo:.3f} %, {100 * hi:.3f} %]"


LEGEND = ("score: the S-N score (fusion's on the same flights); damaging: damaging OMFs caught (the failed lane "
          "passivated before the budget is spent) / damaging; saveable: of them, those the onset oracle saves; "
          "by OMF: those whose healthy twin keeps the budget; false: false passivations / healthy flights; "
          "wrong: wrong-lane isolations; early: passivations before the onset; latency: median, OMF periods; "
          "liquid: liquid currents of 0.5-2 mA isolated; min mA: the smallest liquid current detected (sweep)")


def format_report(rep: dict) -> str:
    """The report as text: one line a suite, the pooled rates, each target's verdict and where it was judged."""
    def frac(r):
        return "-" if not r or r["n"] == 0 else f"{r['k']}/{r['n']}"

    lines = [f"{rep['detector']}: recorded rows in {rep['records']}; fresh stress draws: "
             f"{', '.join(rep['fresh_stress_draws'])} (* below)",
             f"{'suite':<10} {'score (fusion)':>15} {'damaging':>9} {'saveable':>9} {'by OMF':>9} {'false':>10} "
             f"{'wrong':>6} {'early':>6} {'latency':>8} {'liquid':>8} {'min mA':>7}  targets not met"]
    for e in rep["suites"]:
        t = e["targets"]
        d = t["every_damaging"]["value"]
        sc = t["score"]["value"]
        fus = "-" if sc["fusion"] is None else f"{sc['fusion']:.3f}"
        lat, ma = t["latency"]["value"], t["sweep_liquid"]["value"] if e["suite"] == "sweep" else None
        early = e.get("early_passivations")
        bad = [k for k, v in t.items() if v["ok"] is False]
        note = ", ".join(bad) or "none"
        if e["judged"] == ["score"]:
            note = "only the score judged" + (f": {note}" if bad else "")
        wl = t["wrong_lane"]["value"]
        lines.append(f"{e['suite'] + ('*' if e['fresh'] else ''):<10} "
                     f"{'-' if sc['score'] is None else format(sc['score'], '.3f'):>6} ({fus:>6}) "
                     f"{frac(d['damaging']):>9} {frac(d['saveable']):>9} {frac(d['damaging_by_omf']):>9} "
                     f"{frac(t['false_passivations']['value']):>10} {'-' if wl is None else wl['k']:>6} "
                     f"{'-' if early is None else early:>6} {'-' if lat is None else f'{lat:.2f}':>8} "
                     f"{frac(t['small_liquid']['value']):>8} {'-' if ma is None else f'{ma:.2f}':>7}  {note}")
    p = rep["pooled_fresh"]
    n_fresh = len(rep["fresh_stress_draws"])
    lines.append("pooled over the fresh stress draws (Wilson 95 %):")
    for key, text in (("false_passivations", "false passivations / healthy flights"),
                      ("wrong_lane", "wrong lanes / OMF flights"),
                      ("early_passivations", "early passivations / OMF flights"),
                      ("damaging", "damaging OMFs caught"), ("saveable", "saveable damaging OMFs caught"),
                      ("damaging_by_omf", "damaging by their OMF caught"),
                      ("saveable_by_omf", "both (a monitor's to save) caught")):
        over = p[key]["draws"]
        where = "" if len(over) == n_fresh else f"   (over {', '.join(over) or 'none'}: the other rows lack it)"
        lines.append(f"  {text:<38} {_pct(p[key])}{where}")
    t = rep["training_time_s"]["value"]
    lines.append(f"training time recorded in the card: {'-' if t is None else f'{t / 60:.1f} min'}")
    lines.append("targets:")
    for k, text in rep["targets"].items():
        on = rep["judged_on"][k]
        lines.append(f"  {_verdict(rep['overall'][k]):<8} {text}   [{', '.join(on) if on else 'judged nowhere'}]")
    lines += textwrap.wrap("columns: " + LEGEND, 110, subsequent_indent="  ")
    return "\n".join(lines)


def recorded_summary(detectors) -> tuple[str, list[str]]:
    """(text, one line each) of the targets reports of the ``detectors`` folders whose ``eval.json``
    names its fresh stress draws; the others (no recorded held-out rows of that kind) are left out. A
    card whose records cannot be read or do not hold together gets a line saying why, in the text too:
    the main job calls this after its benchmark, which it must not lose."""
    texts, lines = [], []
    for d in detectors:
        name = os.path.basename(os.path.abspath(os.path.normpath(d)))
        try:
            with open(os.path.join(d, "eval.json")) as fh:
                if "fresh_stress_draws" not in json.load(fh):
                    continue
            rep = targets_report(d)
            text = format_report(rep)
        except Exception as exc:  # noqa: BLE001 (a bad card is reported, not fatal to the main job)
            lines.append(f"{name}: not judged: {type(exc).__name__}: {exc}")
            texts.append(lines[-1])
            continue
        verdicts = rep["overall"]
        met = sum(v is True for v in verdicts.values())
        texts.append(text)
        lines.append(f"{name}: {met} of {len(TARGETS)} learned-monitor targets met on its recorded held-out rows "
                     f"(not met: {', '.join(k for k, v in verdicts.items() if v is False) or 'none'}; "
                     f"n/a: {', '.join(k for k, v in verdicts.items() if v is None) or 'none'})")
    return "\n\n".join(texts) + ("\n" if texts else ""), lines


def write_recorded_summary(out_dir: str, detectors) -> list[str]:
    """``out_dir/targets.txt`` (atomically, always, so no earlier run's file is left): the
    :func:`recorded_summary` of ``detectors``; its one-line verdicts returned."""
    from ..outputs import atomic_write_text
    text, lines = recorded_summary(detectors)
    atomic_write_text(os.path.join(out_dir, "targets.txt"),
                      text or "no shipped detector names its fresh stress draws (eval.json: fresh_stress_draws)\n")
    return lines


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
