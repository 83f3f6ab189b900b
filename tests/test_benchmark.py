"""Benchmark harness: suites are fixed, metrics are right on hand-built outcomes, smoke runs end to end."""
import functools
import json
import subprocess
import sys

import pytest

from evaluate.benchmark import flights as FL
from evaluate.benchmark import scoring as SC
from evaluate.benchmark import suites as B
from monitors import registry as R


def _o(**kw):
    base = {"seed": 0, "kind": None, "lane": None, "onset_s": None, "frequency_hz": None, "amplitude": None,
            "flight_s": 10.0, "budget_used": 0.0, "passivated_1": False, "passivated_2": False, "detected": False,
            "detection_time_s": None, "wrong_lane": False, "false_passivation": False, "early_passivation": False,
            "structure_spent": False, "damaging": False, "monitor": "m"}
    base.update(kw)
    return base


def test_metrics_on_hand_built_outcomes():
    outs = [
        _o(),  # healthy, silent
        _o(seed=1, passivated_2=True, false_passivation=True),  # healthy, false passivation
        _o(seed=2, kind="electrical_solid", lane=1, onset_s=2.0, frequency_hz=2.0, damaging=True, detected=True,
           detection_time_s=2.5, passivated_1=True, budget_used=0.4),  # caught in 1 period
        _o(seed=3, kind="electrical_solid", lane=2, onset_s=1.0, frequency_hz=10.0, damaging=True,
           budget_used=1.0, structure_spent=True),  # missed damaging
        _o(seed=4, kind="lvdt_liquid", lane=1, onset_s=1.0, frequency_hz=50.0, detected=True,
           detection_time_s=1.1, passivated_1=True, passivated_2=True, wrong_lane=True, budget_used=0.01),
    ]
    m = SC.leaderboard_row(outs)
    assert (m["damaging_detected"], m["damaging_total"]) == (1, 2)
    assert (m["omf_detected"], m["omf_total"]) == (2, 3)
    assert (m["false_passivations"], m["healthy_flights"]) == (1, 2)
    assert m["false_passivations_per_flight_hour"] == pytest.approx(1 / (20.0 / 3600.0))
    assert m["wrong_lane"] == 1
    assert m["latency_ms_median"] == pytest.approx(300.0)  # median of 500 ms and 100 ms
    assert m["latency_periods_median"] == pytest.approx(3.0)  # median of 1 and 5 periods
    assert m["budget_used_max"] == 1.0
    # per flight: 1, 0, 0.6, 0, 0 (wrong lane)
    assert m["score"] == pytest.approx((1 + 0 + 0.6 + 0 + 0) / 5)
    assert (m["saveable_damaging_detected"], m["saveable_damaging_total"]) == (0, 0)  # no record says saveable
    outs[2]["saveable"], outs[3]["saveable"] = True, False  # the missed one: nobody could have saved it
    m = SC.leaderboard_row(outs)
    assert (m["saveable_damaging_detected"], m["saveable_damaging_total"]) == (1, 1)
    assert m["saveable_damaging_detected_ci95"] == SC.wilson_interval(1, 1)
    assert (m["damaging_detected"], m["damaging_total"]) == (1, 2)  # the headline count is unchanged
    assert (m["damaging_by_omf_detected"], m["damaging_by_omf_total"]) == (0, 0)  # no record says it
    outs[2]["damaging_by_omf"], outs[3]["damaging_by_omf"] = False, True  # the caught one: its twin spends too
    m = SC.leaderboard_row(outs)
    assert (m["damaging_by_omf_detected"], m["damaging_by_omf_total"]) == (0, 1)
    assert m["damaging_by_omf_detected_ci95"] == SC.wilson_interval(0, 1)
    assert (m["saveable_damaging_detected"], m["saveable_damaging_total"]) == (1, 1)
    assert (m["saveable_by_omf_detected"], m["saveable_by_omf_total"]) == (0, 0)  # no flight is both
    outs[2]["damaging_by_omf"] = True
    m = SC.leaderboard_row(outs)
    assert (m["saveable_by_omf_detected"], m["saveable_by_omf_total"]) == (1, 1)
    assert (m["damaging_by_omf_detected"], m["damaging_by_omf_total"]) == (1, 2)


def test_suites_are_fixed():
    a = B.suite_scenarios("smoke")
    b = B.suite_scenarios("smoke")
    assert B.suite_hash(a) == B.suite_hash(b)
    assert B.suite_hash(a) == "b8292ca24486e96b"  # pinned: a changed generator changes every suite
    dev = B.suite_scenarios("dev", 20)
    test = B.suite_scenarios("test", 20)
    assert not {s.seed for s in dev} & {s.seed for s in test}  # held-out seeds
    sweep = B.suite_scenarios("sweep")
    assert len(sweep) == 7 * (1 + 3 + 3 + 3) + 1 + 7 * 4
    assert B.suite_hash(sweep[:71]) == "7202e8fa3ed3725f"  # the grid before the small liquid rows was appended
    assert B.suite_hash(sweep) == "443916e424175e8b"
    assert sorted({s.omf.amplitude for s in sweep[71:]}) == [0.1, 0.2, 0.3, 0.5]


def test_large_and_stress_suites_are_fixed_and_held_out():
    from evaluate.benchmark.stress import STRESS_FAMILIES, family_of
    large = B.suite_scenarios("large")
    stress = B.suite_scenarios("stress")
    stress_dev = B.suite_scenarios("stress_dev")
    assert (len(large), len(stress), len(stress_dev)) == (1000, 1700, 850)
    assert (B.suite_hash(large), B.suite_hash(stress), B.suite_hash(stress_dev)) == (
        "258c4e4e04fdc19f", "aa8a0186c2151e4c", "c4f57e7b415e17fa")
    assert sum(s.omf is None for s in stress) >= 1000  # the false-passivation target needs >= 1,000 healthy
    seeds = [{s.seed for s in x} for x in (B.suite_scenarios("dev"), B.suite_scenarios("test"), large)]
    assert not (seeds[0] & seeds[1]) and not (seeds[0] & seeds[2]) and not (seeds[1] & seeds[2])
    assert not {s.fingerprint() for s in stress} & {s.fingerprint() for s in stress_dev}
    fam = family_of(stress)
    kinds = {f: {s.omf.kind for s, g in zip(stress, fam) if g == f and s.omf} for f in STRESS_FAMILIES}
    assert kinds["small_liquid"] == {"electrical_liquid"} and kinds["spring_manoeuvre"] == {"spring_rupture"}
    assert all(s.omf.frequency_hz >= 30.0 for s, g in zip(stress, fam) if g == "hf_solid")
    assert all(0.25 <= s.omf.amplitude <= 2.0 for s, g in zip(stress, fam) if g == "small_liquid")
    with pytest.raises(ValueError, match="unknown suite"):
        B.suite_scenarios("train")


def test_wide_suite_is_fixed_and_held_out():
    """The wide suite (the wide families past the stress design) is fixed, and none of its flights is
    one of another suite (tests/test_learned.py: nor one the wide training mixture flies)."""
    from evaluate.benchmark.stress import WIDE_FAMILIES
    wide = B.suite_scenarios("wide")
    assert len(wide) == sum(n // 2 for _s, _h, n in WIDE_FAMILIES.values()) == 750
    assert B.suite_hash(wide) == "48a9434b0e0b1010"
    assert sum(s.omf is None for s in wide) == 452
    wide_dev = B.suite_scenarios("wide_dev")
    assert len(wide_dev) == 375 and B.suite_hash(wide_dev) == "717cb4fac090e48b"
    fp = {s.fingerprint() for s in wide}
    for name in ("dev", "test", "large", "stress", "stress_dev", "wide_dev"):
        assert not fp & {s.fingerprint() for s in B.suite_scenarios(name)}, name


@functools.lru_cache(maxsize=None)
def _fingerprints(name: str) -> frozenset:
    """The flights of a suite, as fingerprints (built once per test session)."""
    return frozenset(s.fingerprint() for s in B.suite_scenarios(name))


@pytest.mark.parametrize("name,base,n,suite_hash,healthy", [
    ("stress_b", "stress", 1700, "a12e125623e5b62d", 1058), ("wide_b", "wide", 750, "d17ca63f7c55e4bc", 480),
    ("stress_c", "stress", 1700, "b9a3b90c0243a2a8", 1060), ("wide_c", "wide", 750, "9f6a0dc4430ef8d9", 462),
    ("stress_d", "stress", 1700, "69a63e0e356c63cf", 1056), ("wide_d", "wide", 750, "08b0f7fe6cbb62c1", 469),
    ("stress_e", "stress", 2550, "440999cfdc2d9671", 1577), ("stress_f", "stress", 2550, "18632887b9bc9897", 1563),
    ("stress_g", "stress", 2550, "e92086c08fd60451", 1567), ("stress_h", "stress", 2550, "61f71ec1d675986d", 1543)])
def test_later_held_out_draws_are_fixed_and_fresh(name, base, n, suite_hash, healthy):
    """stress_b / wide_b, stress_c / wide_c, stress_d / wide_d, stress_e, stress_f, stress_g and stress_h: the stress and wide
    families again, seeds of their own, sharing no flight with any other suite (tests/test_learned.py:
    nor with the training mixtures); the refusal of a held-out suite as a tuning suite covers them.
    stress_e to stress_h are 1.5x each family's count: enough healthy flights (>= 1,277) for 0 passivations to
    bound the rate under 0.3 % (Wilson 95 %)."""
    from evaluate.benchmark.stress import family_counts, family_of
    from evaluate.benchmark.scoring import wilson_interval
    from train.supervised import check_tuning_suites
    sc = B.suite_scenarios(name)
    assert len(sc) == n and B.suite_hash(sc) == suite_hash
    assert sum(s.omf is None for s in sc) == healthy
    if base == "stress":
        assert healthy >= 1000 and (n == 1700 or wilson_interval(0, healthy)[1] < 0.003)
    assert [f for f, _ in family_counts(name)] == [f for f, _ in family_counts(base)]
    base_families = family_of(B.suite_scenarios(base), base)
    assert set(family_of(sc, name)) == set(base_families)
    if n == len(base_families):  # a draw of the same size: the same family, flight by flight
        assert family_of(sc, name) == base_families
    fp = _fingerprints(name)
    assert len(fp) == len(sc)
    for other in B.SUITES:
        if other not in (name, "smoke", "sweep"):
            assert not fp & _fingerprints(other), other
    with pytest.raises(ValueError, match="--tuning-suites must be distinct names"):
        check_tuning_suites(f"dev,{name}")


def test_bad_monitor_names():
    with pytest.raises(ValueError, match="unknown monitor"):
        R.make_monitor("no_such_monitor")
    with pytest.raises(ValueError, match="cannot load monitor"):
        R.make_monitor("no_such_module:Thing")


def test_keep_reference_marks_damaging_omfs():
    sweep = B.suite_scenarios("sweep")
    pick = [s for s in sweep if s.omf.kind == "electrical_solid" and s.omf.frequency_hz in (1.0, 30.0)]
    out = FL.fly_suite(pick, ["keep"], jobs=1, progress=False)
    by_f = {o["frequency_hz"]: o for o in out}
    assert by_f[1.0]["damaging"] and not by_f[30.0]["damaging"]  # thesis: 0.3 .. 13 Hz band, not 30 Hz


def test_smoke_benchmark_with_a_user_monitor(tmp_path):
    out = tmp_path / "r.json"
    cmd = [sys.executable, "-m", "evaluate", "benchmark", "--suite", "smoke", "--monitors",
           "monitors.example:DeltaPOscillationMonitor", "--json", str(out), "--jobs", "2"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    res = json.load(open(out))
    assert res["suite"] == "smoke" and res["n_scenarios"] == 12
    row = res["results"][0]
    for key in ("monitor", "damaging_detected", "damaging_total", "false_passivations", "healthy_flights",
                "wrong_lane", "latency_periods_median", "latency_ms_median", "budget_used_max", "score"):
        assert key in row
    assert row["healthy_flights"] >= 1 and 0.0 <= row["score"] <= 1.0


def test_shared_flight_equals_one_flight_per_monitor():
    """fly_all (one flight shared until a monitor acts, then a fork) gives exactly fly()'s outcomes."""
    from hydro_env.env import ElevatorOMFEnv
    from evaluate.benchmark.flights import fly, fly_all
    from evaluate.benchmark.suites import suite_scenarios
    from monitors.registry import make_monitor
    names = ["keep", "force_fight", "residual", "spectral", "band_amplitude"]
    env = ElevatorOMFEnv()
    acted = 0
    for sc in suite_scenarios("smoke")[:8]:
        shared = fly_all({n: make_monitor(n) for n in names}, sc, env)
        assert list(shared) == names
        for n in names:
            alone = fly(make_monitor(n), sc, ElevatorOMFEnv())
            assert shared[n] == alone, (sc.seed, n)
            acted += alone["passivated_1"] or alone["passivated_2"]
    assert acted > 0  # some monitor forked off the shared flight


def test_fork_steps_like_the_original():
    import numpy as np
    from hydro_env.env import ElevatorOMFEnv
    env = ElevatorOMFEnv()
    env.reset(seed=11)
    for _ in range(30):
        env.step(0)
    branch = env.fork()
    a = [env.step(2 if k == 5 else 0) for k in range(60)]
    b = [branch.step(2 if k == 5 else 0) for k in range(60)]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:4] == y[1:4] and x[4]["budget_used"] == y[4]["budget_used"]
    env.step(1)  # stepping the original leaves the branch alone
    assert not branch.batch.passivated_at[0, 0] >= 0


# the held-out test leaderboard as published (docs/benchmark.md), pinned: a change to the plant, the
# scenarios, the monitors or the scoring that moves it turns this red
PINNED_TEST_ROWS = {
    "fusion": dict(score=0.939464487484479, damaging_detected=28, damaging_total=28, omf_detected=66,
                   false_passivations=0, wrong_lane=0, early_passivations=0,
                   latency_periods_median=1.6584197025223593, budget_used_max=0.5963928760332529),
    "force_fight": dict(score=0.9056923740011973, damaging_detected=24, damaging_total=28, omf_detected=50,
                        false_passivations=0, wrong_lane=0, early_passivations=0,
                        latency_periods_median=1.7644482663000272, budget_used_max=1.0200087832259843),
}


def test_test_leaderboard_is_pinned():
    scenarios = B.suite_scenarios("test")
    assert B.suite_hash(scenarios) == "14a7a64ebf877afe"
    rows = {r["monitor"]: r for r in SC.leaderboard(FL.fly_suite(scenarios, list(PINNED_TEST_ROWS), jobs=2))}
    for name, pinned in PINNED_TEST_ROWS.items():
        for k, v in pinned.items():
            assert rows[name][k] == pytest.approx(v, rel=1e-9, abs=0), (name, k)


def test_onset_oracle_and_healthy_twin_tell_what_makes_a_flight_damaging():
    """The onset oracle passivates the failed lane at the first decision at or after the onset. A
    damaging OMF whose keep flight spends the budget before the onset (loads and manoeuvres alone) is
    not saveable, and its healthy twin (no OMF) spends the budget too, at the same time; a 1 Hz solid
    current is saveable and its twin keeps the budget: the OMF makes it damaging. The leaderboard
    counts the caught ones of each."""
    sweep = [s for s in B.suite_scenarios("sweep") if s.omf.kind == "electrical_solid" and s.omf.frequency_hz == 1.0]
    spent_early = [s for s in B.suite_scenarios("stress") if s.seed == 2721264548]  # extreme family, spring rupture
    pick = sweep[:1] + spent_early
    o = FL.fly_onset_oracle(pick[0])
    assert o["detected"] and 0.0 <= o["detection_time_s"] - o["onset_s"] < 0.02 + 1e-9 and not o["structure_spent"]
    out = FL.fly_suite(pick, ["keep", "fusion"], jobs=1)
    keep = [r for r in out if r["monitor"] == "keep"]
    assert [r["damaging"] for r in keep] == [True, True] and [r["saveable"] for r in keep] == [True, False]
    assert keep[1]["flight_s"] < spent_early[0].omf.onset_s  # the keep flight ended before the OMF began
    assert [r["damaging_by_omf"] for r in out] == [True, True, False, False]
    twin = FL.fly_healthy_twin(spent_early[0])
    assert twin["kind"] is None and twin["structure_spent"] and twin["flight_s"] == keep[1]["flight_s"]
    assert twin["seed"] == spent_early[0].seed and not FL.fly_healthy_twin(pick[0])["structure_spent"]
    rows = {r["monitor"]: r for r in SC.leaderboard(out)}
    assert (rows["keep"]["saveable_damaging_detected"], rows["keep"]["saveable_damaging_total"]) == (0, 1)
    assert rows["fusion"]["saveable_damaging_total"] == 1 and rows["fusion"]["damaging_total"] == 2
    assert rows["fusion"]["saveable_damaging_detected"] <= rows["fusion"]["damaging_detected"]
    assert rows["fusion"]["damaging_by_omf_total"] == 1 and rows["keep"]["damaging_by_omf_detected"] == 0
    assert rows["fusion"]["saveable_by_omf_total"] == 1  # the 1 Hz solid current is both
    healthy = next(s for s in B.suite_scenarios("dev") if s.omf is None)
    for f in (FL.fly_onset_oracle, FL.fly_healthy_twin):
        with pytest.raises(ValueError, match="no OMF"):
            f(healthy)
    assert [r["damaging_by_omf"] for r in FL.fly_suite(pick, ["fusion"], jobs=1, oracle=False)] == [None] * 4


def test_benchmark_help_names_every_suite():
    """--suite's help lists every suite the benchmark accepts (a new draw must not be hidden)."""
    from evaluate.__main__ import build_parser
    sub = next(a for a in build_parser()._actions if a.dest == "command").choices["benchmark"]
    text = next(a for a in sub._actions if a.dest == "suite").help
    assert [n for n in B.SUITES if n not in text.replace("|", " ").split()] == []


def test_a_reference_flight_that_diverges_gives_no_label(monkeypatch):
    """The onset oracle's or the twin's flight diverging is said (PlantDivergedError naming the seed),
    and the benchmark then leaves that label None instead of reading a cut-short flight as kept."""
    import numpy as np
    from hydro_env.env import ElevatorOMFEnv
    from hydro_env.simulate import PlantDivergedError
    sc = next(s for s in B.suite_scenarios("sweep") if s.omf.kind == "electrical_solid" and s.omf.frequency_hz == 1.0)
    env = ElevatorOMFEnv()
    real_reset = env.reset

    def corrupted_reset(**kw):
        out = real_reset(**kw)
        env.batch.x[0, 0] = np.nan
        return out
    env.reset = corrupted_reset
    for f in (FL.fly_healthy_twin, FL.fly_onset_oracle):
        with pytest.raises(PlantDivergedError, match=f"reference flight of scenario seed {sc.seed} diverged"):
            f(sc, env)

    def diverged(scenario, env=None):
        raise PlantDivergedError("test")
    monkeypatch.setattr(FL, "fly_healthy_twin", diverged)
    keep = FL.fly_scenarios({"keep": FL.make_monitor("keep")}, [sc])
    assert keep[0]["damaging"] and keep[0]["saveable"] is True and keep[0]["damaging_by_omf"] is None
