"""``python -m evaluate targets``: the learned-monitor targets read off the recorded rows, per suite and pooled."""
import json
import os
import shutil

import pytest

from evaluate.__main__ import main as evaluate_main
from evaluate.benchmark import targets as T

POLICIES = os.path.join(os.path.dirname(__file__), "..", "policies")


def _row(**kw):
    row = {"monitor": "policy:policies/det", "n_flights": 2000, "damaging_detected": 10, "damaging_total": 10,
           "saveable_damaging_detected": 10, "saveable_damaging_total": 10, "omf_detected": 40, "omf_total": 50,
           "false_passivations": 0, "healthy_flights": 1563, "early_passivations": 0, "wrong_lane": 0,
           "small_liquid_isolated": 9, "small_liquid_total": 10, "liquid_min_detected_ma": 0.3,
           "latency_periods_median": 1.0, "score": 0.95}
    row.update(kw)
    return row


def _ok(suite, row, fusion_score=0.9, judged=None):
    res = T.suite_targets(suite, row, {"score": fusion_score}, judged)
    return {k: v["ok"] for k, v in res.items()}


def test_each_target_is_judged_at_its_threshold():
    assert all(_ok("stress_h", _row()).values())  # every threshold met at its edge (True, not None)
    assert _ok("stress_h", _row())["sweep_liquid"] is True and _ok("stress_h", _row(), judged=())["latency"] is None
    # false passivations on a stress draw: none, >= 1,000 healthy flights, upper bound < 0.3 %
    assert _ok("stress_h", _row(false_passivations=1, healthy_flights=1567))["false_passivations"] is False
    assert _ok("stress_h", _row(healthy_flights=1056))["false_passivations"] is False  # 0/1056: bound 0.36 %
    assert _ok("stress_h", _row(healthy_flights=1300))["false_passivations"] is True  # 0/1300: bound 0.29 %
    assert _ok("test", _row(healthy_flights=116))["false_passivations"] is True  # test: none, whatever the count
    assert _ok("test", _row(false_passivations=1, healthy_flights=116))["false_passivations"] is False
    assert _ok("stress_h", _row(wrong_lane=1))["wrong_lane"] is False
    assert _ok("stress_h", _row(damaging_detected=9))["every_damaging"] is False
    assert _ok("stress_h", _row(latency_periods_median=1.01))["latency"] is False
    assert _ok("stress_h", _row(small_liquid_isolated=8))["small_liquid"] is False
    assert _ok("sweep", _row(liquid_min_detected_ma=0.31))["sweep_liquid"] is False
    assert _ok("stress_h", _row(), fusion_score=0.95)["score"] is False  # strictly above fusion's
    assert _ok("stress_h", _row(), fusion_score=0.95, judged=())["score"] is None  # not judged: no verdict


def test_a_judged_target_a_row_cannot_show_is_not_called_met():
    """A row of an older benchmark without a field: no verdict on that suite, and no "met" overall."""
    old = {k: v for k, v in _row().items() if k not in ("latency_periods_median", "wrong_lane")}
    res = T.suite_targets("stress_h", old, {"score": 0.9})
    assert res["latency"]["ok"] is None and res["latency"].get("missing")
    assert res["wrong_lane"]["ok"] is None and res["wrong_lane"].get("missing")
    assert res["every_damaging"]["ok"] is True
    # a field there but null (NaN in the benchmark: nothing detected) is a failure, not a gap in the record
    none = T.suite_targets("sweep", _row(liquid_min_detected_ma=None, latency_periods_median=float("nan")), None)
    assert none["sweep_liquid"]["ok"] is False and none["latency"]["ok"] is False
    nothing = T.suite_targets("stress_h", _row(small_liquid_total=0, small_liquid_isolated=0), None)
    assert nothing["small_liquid"]["ok"] is None and not nothing["small_liquid"].get("missing")  # no such flight
    assert nothing["score"]["ok"] is None and nothing["score"].get("missing")  # no fusion row to compare


def test_the_issue_scope_decides_which_suite_is_judged_on_what():
    flight = set(T.TARGETS) - {"sweep_liquid", "training_time"}
    assert set(T.judged_targets("stress_h", fresh=True)) == flight
    assert T.judged_targets("test", fresh=False) == T.judged_targets("large", fresh=False) \
        == T.judged_targets("stress_h", fresh=True)
    assert T.judged_targets("sweep", fresh=False) == ("sweep_liquid", "score")
    assert T.judged_targets("stress_d", fresh=False) == ("score",)  # a stress draw that is not fresh: the score only
    assert T.judged_targets("wide_d", fresh=True) == ("score",)  # past the stress design
    assert T.judged_targets("stress_dev", fresh=True, has_fusion=False) == ()  # a tuning suite, no fusion row


def test_the_shipped_detectors_pooled_rates_are_the_docs():
    """The numbers of docs/learned_monitors.md's summary come from the recorded rows by this command."""
    six = T.targets_report(os.path.join(POLICIES, "cnn_omf_six18k"))
    p = six["pooled_fresh"]
    assert (p["false_passivations"]["k"], p["false_passivations"]["n"]) == (1, 4673)
    assert (p["wrong_lane"]["k"], p["wrong_lane"]["n"]) == (0, 2977)
    assert (p["damaging_by_omf"]["k"], p["damaging_by_omf"]["n"]) == (1221, 1221)
    assert p["false_passivations"]["ci95"][1] < 0.003
    assert six["overall"] == {"wrong_lane": True, "false_passivations": False, "every_damaging": False,
                              "latency": True, "small_liquid": True, "sweep_liquid": True, "score": True,
                              "training_time": True}
    bad = {e["suite"]: [k for k, v in e["targets"].items() if v["ok"] is False] for e in six["suites"]}
    assert bad["stress_g"] == ["false_passivations", "every_damaging"] and bad["stress_f"] == ["every_damaging"]
    assert bad["stress_d"] == [] and bad["test"] == bad["large"] == bad["sweep"] == []
    quad = T.targets_report(os.path.join(POLICIES, "cnn_omf_quad"))
    q = quad["pooled_fresh"]
    assert (q["false_passivations"]["k"], q["false_passivations"]["n"]) == (6, 7306)
    assert (q["damaging_by_omf"]["k"], q["damaging_by_omf"]["n"]) == (1841, 1842)  # one lost on stress_d
    assert q["damaging_by_omf"]["draws"] == ["stress_d", "stress_e", "stress_f", "stress_g", "stress_h"]
    assert q["saveable_by_omf"]["draws"] == ["stress_d", "stress_e", "stress_f", "stress_h"]  # stress_g's rows predate it
    assert [e["suite"] for e in quad["suites"] if e["fresh"]] == ["stress_d", "stress_e", "stress_f", "stress_g",
                                                                 "stress_h"]
    text = T.format_report(six)
    assert "1/4673" in text and "NOT MET" in text and "stress_g*" in text


def _copy_cards(tmp_path, names=("cnn_omf_six18k", "cnn_omf_quad", "cnn_omf_six")):
    for n in names:
        shutil.copytree(os.path.join(POLICIES, n), tmp_path / n)
    return tmp_path


def test_rows_that_disagree_between_cards_are_refused(tmp_path):
    root = _copy_cards(tmp_path)
    path = root / "cnn_omf_quad" / "eval.json"
    ev = json.loads(path.read_text())
    row = next(r for r in ev["suites"]["stress_h"]["results"] if r["monitor"] == "policy:policies/cnn_omf_six18k")
    row["score"] *= 1 + 1e-12  # a rate within the runs' rounding: the same row
    path.write_text(json.dumps(ev))
    assert T.targets_report(str(root / "cnn_omf_six18k"))["pooled_fresh"]["false_passivations"]["n"] == 4673
    row["false_passivations"] += 1  # a count that differs: one of the two records is wrong
    path.write_text(json.dumps(ev))
    with pytest.raises(ValueError, match="disagree on policy:policies/cnn_omf_six18k's row of stress_h"):
        T.targets_report(str(root / "cnn_omf_six18k"))


def test_bad_input_is_named(tmp_path, capsys):
    with pytest.raises(ValueError, match="DETECTOR .* no detector.json"):
        T.targets_report(str(tmp_path))
    root = _copy_cards(tmp_path)
    path = root / "cnn_omf_six18k" / "eval.json"
    ev = json.loads(path.read_text())
    for bad, msg in ((None, "'fresh_stress_draws' must list"), ([], "at least one"),
                     (["stress_f", "wide_d"], "held-out stress suites"), (["stress_f", "stress_f"], "once each"),
                     (["stress_z"], r"fresh_stress_draws \['stress_z'\] have no row")):
        path.write_text(json.dumps({**ev, "fresh_stress_draws": bad}))
        with pytest.raises(ValueError, match=msg):
            T.targets_report(str(root / "cnn_omf_six18k"))
    # a fresh draw flown under two suite hashes would be pooled twice; a suite the targets need, missing
    path.write_text(json.dumps(ev))
    quad = root / "cnn_omf_quad" / "eval.json"
    qev = json.loads(quad.read_text())
    qev["suites"]["stress_g"] = {**qev["suites"]["stress_g"], "suite_hash": "0" * 16}
    quad.write_text(json.dumps(qev))
    with pytest.raises(ValueError, match=r"rows of \['stress_g'\] under more than one suite hash"):
        T.targets_report(str(root / "cnn_omf_six18k"))
    shutil.copy(os.path.join(POLICIES, "cnn_omf_quad", "eval.json"), quad)
    path.write_text(json.dumps({**ev, "suites": {k: v for k, v in ev["suites"].items() if k != "sweep"}}))
    with pytest.raises(ValueError, match=r"no row of cnn_omf_six18k on \['sweep'\]"):
        T.targets_report(str(root / "cnn_omf_six18k"))
    # the command line: one line naming the problem, status 2; an existing --json refused before anything is read
    out = tmp_path / "t.json"
    out.write_text("keep")
    assert evaluate_main(["targets", os.path.join(POLICIES, "cnn_omf_six18k"), "--json", str(out)]) == 2
    assert out.read_text() == "keep" and "--json" in capsys.readouterr().err
    assert evaluate_main(["targets", os.path.join(POLICIES, "cnn_omf_six18k"), "--json", str(out), "--force"]) == 0
    assert json.loads(out.read_text())["pooled_fresh"]["false_passivations"]["k"] == 1


def test_the_docs_summary_is_the_commands_output():
    """docs/learned_monitors.md shows what `python -m evaluate targets policies/cnn_omf_six18k` prints."""
    doc = open(os.path.join(os.path.dirname(__file__), "..", "docs", "learned_monitors.md")).read()
    start = doc.index("cnn_omf_six18k: recorded rows in ")
    block = doc[start:doc.index("```", start)].rstrip("\n").splitlines()
    printed = T.format_report(T.targets_report(os.path.join(POLICIES, "cnn_omf_six18k"))).splitlines()
    assert block[1:] == printed[1:]  # the first line names the records folder as seen from where it ran


def test_the_main_job_summary_covers_the_cards_that_name_their_fresh_draws(tmp_path):
    names = ["cnn_omf", "cnn_omf_quad", "cnn_omf_six18k"]
    text, lines = T.recorded_summary([os.path.join(POLICIES, n) for n in names])
    assert [x.split(":")[0] for x in lines] == ["cnn_omf_quad", "cnn_omf_six18k"]  # cnn_omf names none
    assert "6 of 8" in lines[1] and "false_passivations, every_damaging" in lines[1]
    assert text.count("pooled over the fresh stress draws") == 2
    root = _copy_cards(tmp_path)  # a card whose rows do not hold together is named, the others still reported
    ev = json.loads((root / "cnn_omf_six18k" / "eval.json").read_text())
    (root / "cnn_omf_six18k" / "eval.json").write_text(json.dumps({**ev, "fresh_stress_draws": ["stress_z"]}))
    text, lines = T.recorded_summary([str(root / "cnn_omf_six18k"), str(root / "cnn_omf_quad")])
    assert lines[0].startswith("cnn_omf_six18k: not judged:") and lines[1].startswith("cnn_omf_quad: 4 of 8")


def test_the_main_job_writes_the_summary_always_and_a_bad_card_into_it(tmp_path, monkeypatch):
    root = _copy_cards(tmp_path / "cards")
    out = tmp_path / "report"
    out.mkdir()
    (out / "targets.txt").write_text("an earlier run's")
    lines = T.write_recorded_summary(str(out), [str(root / "cnn_omf_six18k")])
    assert lines[0].startswith("cnn_omf_six18k: 6 of 8") and "1/4673" in (out / "targets.txt").read_text()
    (root / "cnn_omf_six18k" / "eval.json").write_text("{not json")
    lines = T.write_recorded_summary(str(out), [str(root / "cnn_omf_six18k")])
    assert "not judged: JSONDecodeError" in lines[0] and lines[0] in (out / "targets.txt").read_text()
    assert T.write_recorded_summary(str(out), []) == [] and "no shipped detector" in (out / "targets.txt").read_text()
    monkeypatch.chdir(os.path.join(POLICIES, "cnn_omf_six18k"))  # `targets .` from inside the card
    assert T.targets_report(".")["detector"] == "cnn_omf_six18k"
