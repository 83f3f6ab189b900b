"""Scenarios (hydro_env.scenarios): serialisation, determinism, limits, distributions, validation, smoke run."""
import dataclasses
import math
import pickle
import re

import numpy as np
import pytest

from hydro_env import OMF, PlantParameters, calibrated, simulate, thesis_nominal
from hydro_env.scenarios import (COMMAND_MAX_DEG, COMMAND_MIN_DEG, RATE_LIMIT_DEG_S, TOLERANCE_DELTAS, HingeMoment,
                                 Scenario, ScenarioGenerator, Segment, SensorNoise, as_scenario)

GEN = ScenarioGenerator()
N_STAT = 2000
SAMPLES = [GEN.sample(s) for s in range(N_STAT)]
OMFS = [s.omf for s in SAMPLES if s.omf is not None]


# ---------------------------------------------------------------------------- serialisation
@pytest.mark.parametrize("seed", [0, 1, 2, 3, 17, 123456789])
def test_json_round_trip_equals_the_original(seed):
    s = GEN.sample(seed)
    back = Scenario.from_json(s.to_json())
    assert back == s
    assert back.to_json() == s.to_json()
    assert Scenario.from_dict(s.to_dict()) == s
    assert pickle.loads(pickle.dumps(s)) == s
    assert hash(back) == hash(s) and back.fingerprint() == s.fingerprint()
    assert np.array_equal(back.command_deg(), s.command_deg())


def test_both_healthy_and_omf_scenarios_round_trip():
    healthy = next(s for s in SAMPLES if s.healthy)
    faulty = next(s for s in SAMPLES if not s.healthy)
    for s in (healthy, faulty):
        assert as_scenario(s.to_json()) == s and as_scenario(s.to_dict()) == s and as_scenario(s) is s
    assert Scenario.from_json(faulty.to_json()).omf == faulty.omf and isinstance(faulty.omf, OMF)


def test_a_scenario_is_immutable():
    s = GEN.sample(5)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.seed = 6
    with pytest.raises(TypeError):
        s.tolerances["lvdt_gain"] = (1.0, 1.0)


def test_hand_written_scenario_from_plain_dicts():
    s = Scenario.from_dict({
        "seed": 3, "duration_s": 2.0,
        "command": [{"kind": "step", "start_s": 0.0, "duration_s": 1.0, "level_deg": 5},
                    {"kind": "hold", "start_s": 1.0, "duration_s": 1.0}],
        "hinge_moment": {"gain_inlbf_per_deg": 100.0},
        "omf": {"kind": "electrical_solid", "lane": 2, "onset_s": 1.0, "frequency_hz": 50.0, "amplitude": 100.0,
                "waveform": "square"},
    })
    assert s.command[0] == Segment("step", 0.0, 1.0, level_deg=5.0)
    assert s.omf == OMF("electrical_solid", 2, 1.0, 50.0, 100.0, "square", 0.0)
    assert s.noise == SensorNoise() and s.tolerances == {}
    assert Scenario.from_json(s.to_json()) == s


# ---------------------------------------------------------------------------- determinism
def test_same_seed_gives_identical_scenario_and_arrays():
    a, b = ScenarioGenerator().sample(42), ScenarioGenerator().sample(42)
    assert a == b and a.to_json() == b.to_json()
    assert np.array_equal(a.command_deg(), b.command_deg())
    assert np.array_equal(a.hinge_moment_inlbf(), b.hinge_moment_inlbf())
    assert a.parameter_values() == b.parameter_values()
    assert np.array_equal(a.noise_rng().normal(size=5), b.noise_rng().normal(size=5))


def test_seed_zero_is_pinned():
    """Cross-machine / cross-version reproducibility: fails if the generator's defaults or draw order
    change (then re-pin on purpose, and say so: saved suites replay differently)."""
    s = GEN.sample(0)
    assert s.omf.kind == "spring_rupture" and s.omf.onset_s == 3.053233
    assert s.command[0].kind == "sine_sweep" and s.command[0].f1_hz == 4.217822358
    assert s.tolerances["lvdt_gain"] == (0.9964274964, 0.9963374922)
    assert s.fingerprint() == "2dc5020f8db4843efb13f04c7e348d267dcc1b93965c4b60406214486c15981a"


def test_different_seeds_differ():
    jsons = {s.to_json().replace(f'"seed": {s.seed}', "") for s in SAMPLES[:200]}
    assert len(jsons) == 200
    assert not np.array_equal(SAMPLES[0].command_deg(), SAMPLES[1].command_deg())


def test_parts_draw_from_independent_streams():
    other = ScenarioGenerator(manoeuvre_weights={"step": 1.0}, hm_gain_range_inlbf_per_deg=(0.0, 10.0))
    for seed in range(20):
        a, b = GEN.sample(seed), other.sample(seed)
        assert a.omf == b.omf and a.tolerances == b.tolerances
        assert a.command != b.command


def test_suites_by_name_and_by_seeds():
    s1, s2 = GEN.suite("test", 5), GEN.suite("test", 5)
    assert s1 == s2 and len({s.seed for s in s1}) == 5
    assert GEN.suite("train", 5) != s1
    assert GEN.suite([3, 4]) == [GEN.sample(3), GEN.sample(4)]
    with pytest.raises(ValueError, match="n"):
        GEN.suite("test")
    with pytest.raises(ValueError, match="n = 3"):
        GEN.suite([1, 2], 3)


# ---------------------------------------------------------------------------- commands and loads
@pytest.mark.parametrize("frame_period_s", [0.002, 0.001])
def test_commands_within_limits_and_rate_limit(frame_period_s):
    for s in SAMPLES[:300]:
        c = s.command_deg(frame_period_s)
        assert c.shape == (s.n_frames(frame_period_s),) and np.all(np.isfinite(c))
        assert c.min() >= COMMAND_MIN_DEG and c.max() <= COMMAND_MAX_DEG
        step = RATE_LIMIT_DEG_S * frame_period_s + 1e-9
        assert np.abs(np.diff(c)).max() <= step and abs(c[0]) <= step
        raw = s.command_deg(frame_period_s, rate_limited=False)
        assert raw.min() >= COMMAND_MIN_DEG and raw.max() <= COMMAND_MAX_DEG


def test_sampled_sweeps_and_ramps_stay_below_the_rate_limit_unaided():
    """The generator keeps sweeps and ramps below 40 deg/s, so the limiter only shapes steps/doublet edges."""
    for s in SAMPLES[:300]:
        for seg in s.command:
            if seg.kind == "sine_sweep":
                assert 2 * math.pi * max(seg.f0_hz, seg.f1_hz) * abs(seg.amplitude_deg) <= RATE_LIMIT_DEG_S
            assert seg.kind in ("hold", "step", "ramp", "doublet", "sine_sweep")
        assert s.command[0].start_s == 0.0 and abs(s.command[-1].end_s - s.duration_s) < 1e-6
    kinds = {seg.kind for s in SAMPLES[:100] for seg in s.command}
    assert kinds == {"hold", "step", "ramp", "doublet", "sine_sweep"}


def _one(seg, duration_s=2.0):
    return Scenario(duration_s=duration_s, command=(seg,))


def test_segment_shapes():
    t = np.arange(1000) * 0.002
    ramp = _one(Segment("ramp", 0.0, 1.0, level_deg=10.0)).command_deg()
    assert ramp[250] == pytest.approx(5.0) and np.all(ramp[500:] == 10.0)
    step = _one(Segment("step", 0.5, 1.0, level_deg=-20.0)).command_deg()
    assert np.all(step[:250] == 0.0) and np.all(step[750:] == -20.0)
    assert step[250] == pytest.approx(-0.08) and step[260] == pytest.approx(-0.88)  # the 40 deg/s limiter
    doublet = _one(Segment("doublet", 0.0, 1.0, amplitude_deg=2.0)).command_deg()
    assert doublet[125] == 2.0 and doublet[375] == -2.0 and doublet[800] == 0.0
    sine = _one(Segment("sine_sweep", 0.0, 2.0, amplitude_deg=1.0, f0_hz=1.0, f1_hz=1.0, sweep="linear"))
    assert np.allclose(sine.command_deg(), np.sin(2 * np.pi * t), atol=1e-12)

    def crossings(law):
        c = _one(Segment("sine_sweep", 0.0, 2.0, amplitude_deg=1.0, f0_hz=0.5, f1_hz=4.0, sweep=law)).command_deg()
        return int(np.sum(np.diff(np.sign(c[1:])) != 0))

    # cycles: linear (f0 + f1)/2 T = 4.5, log f0 T (k - 1)/ln k = 3.37 (k = 8)
    assert crossings("linear") == 8 and crossings("log") == 6


def test_hinge_moment_opposes_the_command_and_stays_within_half_of_23200():
    s = Scenario(duration_s=2.0, command=(Segment("step", 0.0, 2.0, level_deg=15.0),),
                 hinge_moment=HingeMoment(gain_inlbf_per_deg=1000.0))
    hm = s.hinge_moment_inlbf()
    assert hm[-1] == -11600.0 and np.all(hm <= 0.0)  # eq 3.36: negative opposes +15 deg; 4.1.1 limit
    gust = Scenario(duration_s=2.0, hinge_moment=HingeMoment(gust_amplitude_inlbf=3000.0, gust_start_s=0.5,
                                                             gust_duration_s=1.0)).hinge_moment_inlbf()
    assert gust[0] == 0.0 and gust[500] == pytest.approx(3000.0) and gust[900] == 0.0
    for s in SAMPLES[:300]:
        assert np.abs(s.hinge_moment_inlbf()).max() <= 0.5 * 23200.0
    assert any(s.hinge_moment.gust_duration_s > 0 for s in SAMPLES[:50])


# ---------------------------------------------------------------------------- distributions
def test_healthy_share_is_within_three_sigma():
    for frac, samples in ((0.5, SAMPLES), (0.2, [ScenarioGenerator(healthy_fraction=0.2).sample(s)
                                                   for s in range(N_STAT)])):
        share = np.mean([s.healthy for s in samples])
        assert abs(share - frac) <= 3 * math.sqrt(frac * (1 - frac) / N_STAT)
    assert all(ScenarioGenerator(healthy_fraction=1.0).sample(s).healthy for s in range(50))
    assert not any(ScenarioGenerator(healthy_fraction=0.0).sample(s).healthy for s in range(50))


def test_omf_frequencies_are_log_uniform_over_0p1_to_100_hz():
    f = np.array([o.frequency_hz for o in OMFS if o.kind != "spring_rupture"])
    assert len(f) > 600 and f.min() >= 0.1 and f.max() <= 100.0
    x = np.sort(np.log10(f))
    assert abs(np.median(x) - 0.5) < 0.1  # median near 3.16 Hz
    cdf = (x + 1.0) / 3.0
    n = len(x)
    ks = max(np.max(np.arange(1, n + 1) / n - cdf), np.max(cdf - np.arange(n) / n))
    assert ks < 1.36 / math.sqrt(n)  # 5 % critical value
    # a linear-uniform draw would fail the same check
    lin = np.sort(np.log10(np.random.default_rng(0).uniform(0.1, 100.0, n)))
    cdf = (lin + 1.0) / 3.0
    assert max(np.max(np.arange(1, n + 1) / n - cdf), np.max(cdf - np.arange(n) / n)) > 1.36 / math.sqrt(n)


def test_omf_fields_follow_the_settings():
    ranges = GEN.amplitude_ranges
    kinds = {}
    for s in SAMPLES:
        o = s.omf
        if o is None:
            continue
        kinds[o.kind] = kinds.get(o.kind, 0) + 1
        assert 0.1 * s.duration_s - 1e-6 <= o.onset_s <= 0.6 * s.duration_s + 1e-6
        assert o.lane in (1, 2) and o.waveform in ("square", "sine", "triangle")
        if o.kind == "spring_rupture":
            assert o.amplitude == 0.0
        else:
            lo, hi = ranges[o.kind]
            assert lo <= o.amplitude <= hi
        assert OMF.from_dict(o.to_dict()) == o and s.failures() == (o,)
    n = sum(kinds.values())
    assert set(kinds) == {"electrical_solid", "electrical_liquid", "lvdt_solid", "lvdt_liquid", "spring_rupture"}
    for k, c in kinds.items():  # equal weights
        assert abs(c / n - 0.2) <= 3 * math.sqrt(0.2 * 0.8 / n), k
    lanes = [o.lane for o in OMFS]
    assert abs(np.mean(lanes) - 1.5) <= 3 * 0.5 / math.sqrt(len(lanes))
    amp = np.log10([o.amplitude for o in OMFS if o.kind == "electrical_liquid"])
    assert abs(np.median(amp) - 0.5 * (math.log10(0.25) + math.log10(8.0))) < 0.15  # log-uniform
    only = ScenarioGenerator(healthy_fraction=0.0, omf_kind_weights={"lvdt_liquid": 1.0}, lanes=(2,))
    assert all(only.sample(s).omf.kind == "lvdt_liquid" and only.sample(s).omf.lane == 2 for s in range(20))


# ---------------------------------------------------------------------------- tolerances
@pytest.mark.parametrize("scale", [0.0, 1.0, 3.0])
def test_tolerance_draws_stay_within_delta_times_scale(scale):
    gen = ScenarioGenerator(tolerance_scale=scale)
    nominal = thesis_nominal()
    draws = {k: [] for k in TOLERANCE_DELTAS}
    for seed in range(300):
        tol = gen.sample(seed).tolerances
        assert set(tol) == set(TOLERANCE_DELTAS)
        for k, (how, delta) in TOLERANCE_DELTAS.items():
            x0 = nominal[k][0]
            d = delta * scale * (x0 if how == "rel" else 1.0)
            for v in tol[k]:
                assert x0 - d - 1e-12 * abs(x0) <= v <= x0 + d + 1e-12 * abs(x0), (k, v)
                draws[k].append((v - x0) / d if d > 0 else 0.0)
    if scale > 0:
        for k, u in draws.items():  # uniform over the whole band, independently per actuator
            assert min(u) < -0.95 and max(u) > 0.95, k
            u = np.array(u).reshape(-1, 2)
            assert abs(np.corrcoef(u[:, 0], u[:, 1])[0, 1]) < 0.2, k
    else:
        assert all(max(map(abs, u)) == 0.0 for u in draws.values())


@pytest.mark.parametrize("scale", [1.0, 4.0])
def test_parameter_values_pass_plant_validation(scale):
    gen = ScenarioGenerator(tolerance_scale=scale)
    for seed in range(40):
        s = gen.sample(seed)
        q = s.parameter_values()
        PlantParameters(q)
        for k, v in s.tolerances.items():
            assert q[k] == v
        a1, a2 = q["piston_area_in2"]
        assert q["chamber1_neutral_volume_in3"] == (1.2 * a1 * 1.5, 1.2 * a2 * 1.5)
        assert q["chamber2_neutral_volume_in3"] == (1.2 * a1 * 2.0, 1.2 * a2 * 2.0)
        assert q["pid_form"] == calibrated()["pid_form"]  # base defaults to calibrated()
    assert GEN.sample(1).parameter_values(thesis_nominal())["pid_form"] == thesis_nominal()["pid_form"]


def test_parameter_values_reject_an_infeasible_geometry():
    s = Scenario(duration_s=1.0, tolerances={"horn_radius_in": (1.0, 4.0)})
    with pytest.raises(ValueError, match="kinematics"):
        s.parameter_values()


# ---------------------------------------------------------------------------- noise
def test_sensor_noise_and_quantisation():
    n = SensorNoise()
    rng = np.random.default_rng(0)
    x = n.apply("lvdt", np.full(20000, 0.3), rng)
    q = n.lvdt_quantum_in
    assert np.allclose(x / q, np.round(x / q), atol=1e-9)
    assert abs(x.mean() - 0.3) < q and 0.5 * n.lvdt_noise_in < x.std() < 3 * q
    p = n.apply("pressure", np.full(20000, 1600.0), rng)
    assert abs(p.std() - math.hypot(n.pressure_noise_psi, n.pressure_quantum_psi / math.sqrt(12))) < 0.1
    c = SensorNoise(current_noise_ma=0.0).apply("current", np.array([1.23456]), rng)
    assert c[0] == 1.23456
    with pytest.raises(ValueError, match="sensor"):
        n.apply("thermometer", [1.0], rng)


# ---------------------------------------------------------------------------- validation
SEG = {"kind": "step", "start_s": 0.0, "duration_s": 1.0, "level_deg": 5.0}
OMF_D = {"kind": "electrical_liquid", "lane": 1, "onset_s": 0.5, "frequency_hz": 10.0, "amplitude": 1.0,
         "waveform": "sine"}


def _sc(**kw):
    d = {"seed": 1, "duration_s": 2.0, "command": [SEG], "omf": OMF_D}
    d.update(kw)
    return Scenario.from_dict(d)


def _seg(**kw):
    return _sc(command=[{**SEG, **kw}])


_NUM = r"-?(\d[\d.e+-]*|inf)"
# what an error must say besides the field's name: an interval of numbers ([lo, hi], (0, duration_s = 2.0]),
# the allowed choices or fields, or the one rule that was broken
ALLOWED = re.compile("|".join([
    rf"[\[(]{_NUM}, ({_NUM}|duration_s( = {_NUM})?)[\])]",
    r"allowed( fields)?: \[\'", r"needs field \'", r"missing (field )?\'", r"subset of \(1, 2\)",
    r"must be > 0 for a", r"each starting at or after \d", r"allowed types \[", r"weights must not all be zero",
    r"a list of segments \(kinds \[\'", r"must be a pair \((actuator 1|low, high)",
]))

BAD_SCENARIOS = [
    (lambda: Scenario.from_dict({"seed": 1, "colour": "red"}), "colour"),
    (lambda: _sc(seed=-1), "seed"),
    (lambda: _sc(seed=True), "seed"),
    (lambda: _sc(duration_s=float("nan")), "duration_s"),
    (lambda: _sc(duration_s=-1.0), "duration_s"),
    (lambda: _sc(duration_s=float("inf")), "duration_s"),
    (lambda: _sc(command="step"), "command"),
    (lambda: _seg(kind="spin"), "command[0].kind"),
    (lambda: _seg(start_s=-0.1), "command[0].start_s"),
    (lambda: _seg(duration_s=-0.1), "command[0].duration_s"),
    (lambda: _seg(duration_s=5.0), "command[0]"),
    (lambda: _seg(level_deg=20.0), "command[0].level_deg"),
    (lambda: _seg(level_deg=-26.0), "command[0].level_deg"),
    (lambda: _seg(level_deg=float("nan")), "command[0].level_deg"),
    (lambda: _seg(amplitude_deg=1.0), "amplitude_deg"),
    (lambda: _seg(wobble=1.0), "wobble"),
    (lambda: _sc(command=[{"kind": "step", "start_s": 0.0, "duration_s": 1.0}]), "level_deg"),
    (lambda: _sc(command=[{"kind": "step", "duration_s": 1.0, "level_deg": 1.0}]), "start_s"),
    (lambda: _sc(command=[SEG, {**SEG, "start_s": 0.5}]), "command[1].start_s"),
    (lambda: _sc(command=[{"kind": "ramp", "start_s": 0.0, "duration_s": 0.1, "level_deg": 10.0}]), "ramp rate"),
    (lambda: _sc(command=[{"kind": "ramp", "start_s": 0.0, "duration_s": 0.0, "level_deg": 10.0}]), "ramp rate"),
    (lambda: _sc(command=[SEG, {"kind": "doublet", "start_s": 1.0, "duration_s": 1.0, "amplitude_deg": 12.0}]),
     "command[1].amplitude_deg"),
    (lambda: _sc(command=[{"kind": "sine_sweep", "start_s": 0.0, "duration_s": 1.0, "amplitude_deg": 1.0,
                           "f0_hz": 0.0, "f1_hz": 1.0, "sweep": "log"}]), "command[0].f0_hz"),
    (lambda: _sc(command=[{"kind": "sine_sweep", "start_s": 0.0, "duration_s": 1.0, "amplitude_deg": 1.0,
                           "f0_hz": 1.0, "f1_hz": 30.0, "sweep": "log"}]), "command[0].f1_hz"),
    (lambda: _sc(command=[{"kind": "sine_sweep", "start_s": 0.0, "duration_s": 1.0, "amplitude_deg": 1.0,
                           "f0_hz": 1.0, "f1_hz": 2.0, "sweep": "cubic"}]), "command[0].sweep"),
    (lambda: _sc(command=[{"kind": "doublet", "start_s": 0.0, "duration_s": 0.0, "amplitude_deg": 1.0}]),
     "command[0].duration_s"),
    (lambda: _sc(hinge_moment={"limit_inlbf": 30000.0}), "hinge_moment.limit_inlbf"),
    (lambda: _sc(hinge_moment={"offset_inlbf": 12000.0}), "hinge_moment.offset_inlbf"),
    (lambda: _sc(hinge_moment={"gain_inlbf_per_deg": float("inf")}), "hinge_moment.gain_inlbf_per_deg"),
    (lambda: _sc(hinge_moment={"gust_amplitude_inlbf": 100.0, "gust_start_s": 1.5, "gust_duration_s": 1.0}),
     "gust window"),
    (lambda: _sc(hinge_moment={"gust_duration_s": -1.0}), "hinge_moment.gust_duration_s"),
    (lambda: _sc(hinge_moment={"spring": 1.0}), "spring"),
    (lambda: _sc(tolerances={"supply_pressure_psi": (3000.0, 3000.0)}), "supply_pressure_psi"),
    (lambda: _sc(tolerances={"lvdt_gain": (1.0,)}), "lvdt_gain"),
    (lambda: _sc(tolerances={"lvdt_gain": (1.0, float("nan"))}), "lvdt_gain"),
    (lambda: _sc(tolerances={"piston_area_in2": (0.0, 2.0)}), "piston_area_in2"),
    (lambda: _sc(tolerances={"friction_lbf": (-1.0, 150.0)}), "friction_lbf"),
    (lambda: _sc(noise={"lvdt_noise_in": -1e-4}), "noise.lvdt_noise_in"),
    (lambda: _sc(noise={"pressure_quantum_psi": float("nan")}), "noise.pressure_quantum_psi"),
    (lambda: _sc(noise={"hum": 1.0}), "hum"),
    (lambda: _sc(omf={**OMF_D, "kind": "gremlin"}), "omf.kind"),
    (lambda: _sc(omf={**OMF_D, "lane": 3}), "omf.lane"),
    (lambda: _sc(omf={**OMF_D, "onset_s": 5.0}), "omf.onset_s"),
    (lambda: _sc(omf={**OMF_D, "onset_s": -0.1}), "omf.onset_s"),
    (lambda: _sc(omf={**OMF_D, "frequency_hz": 0.0}), "omf.frequency_hz"),
    (lambda: _sc(omf={**OMF_D, "frequency_hz": 300.0}), "omf.frequency_hz"),
    (lambda: _sc(omf={**OMF_D, "frequency_hz": float("nan")}), "omf.frequency_hz"),
    (lambda: _sc(omf={**OMF_D, "amplitude": -1.0}), "omf.amplitude"),
    (lambda: _sc(omf={**OMF_D, "kind": "lvdt_solid", "amplitude": 5.0}), "omf.amplitude"),
    (lambda: _sc(omf={**OMF_D, "waveform": "sawtooth"}), "omf.waveform"),
    (lambda: _sc(omf={**OMF_D, "phase_rad": 10.0}), "omf.phase_rad"),
    (lambda: _sc(omf={k: v for k, v in OMF_D.items() if k != "amplitude"}), "amplitude"),
    (lambda: _sc(omf={**OMF_D, "severity": 2}), "severity"),
    (lambda: _sc().n_frames(0.0), "frame_period_s"),
    (lambda: as_scenario(42), "scenario"),
]


@pytest.mark.parametrize("make, field", BAD_SCENARIOS, ids=[f for _, f in BAD_SCENARIOS])
def test_bad_scenario_inputs_raise_value_error_naming_the_field(make, field):
    with pytest.raises(ValueError) as e:
        make()
    msg = str(e.value)
    assert field in msg
    assert ALLOWED.search(msg), f"{msg!r} does not say what is allowed"


def test_the_valid_baseline_of_the_bad_inputs_is_valid():
    assert _sc().omf.kind == "electrical_liquid" and _seg().command[0].level_deg == 5.0


BAD_SETTINGS = [
    ("duration_s", 0.0), ("duration_s", float("nan")), ("healthy_fraction", 1.5), ("healthy_fraction", -0.1),
    ("omf_kind_weights", {"gremlin": 1.0}), ("omf_kind_weights", {"lvdt_solid": -1.0}),
    ("omf_kind_weights", {"lvdt_solid": 0.0}), ("lanes", (3,)), ("lanes", ()),
    ("onset_fraction_range", (0.5, 0.2)), ("onset_fraction_range", (0.1, 1.5)),
    ("frequency_range_hz", (0.0, 100.0)), ("frequency_range_hz", (0.1, 1000.0)), ("frequency_range_hz", (10.0,)),
    ("amplitude_ranges", {"electrical_solid": (8.0, 100.0)}),  # liquid kinds missing
    ("amplitude_ranges", {"electrical_solid": (0.0, 100.0), "electrical_liquid": (0.25, 8.0),
                          "lvdt_solid": (0.005, 0.1), "lvdt_liquid": (0.002, 0.05)}),
    ("amplitude_ranges", {"electrical_solid": (8.0, 100.0), "electrical_liquid": (0.25, 8.0),
                          "lvdt_solid": (0.005, 3.0), "lvdt_liquid": (0.002, 0.05)}),
    ("waveform_weights", {"sawtooth": 1.0}), ("tolerance_scale", -1.0), ("tolerance_scale", 5.0),
    ("noise", {"lvdt_noise_in": -1.0}), ("manoeuvre_weights", {"loop": 1.0}),
    ("segment_duration_range_s", (0.0, 1.0)), ("segment_duration_range_s", (1.0, 20.0)),
    ("level_range_deg", (-30.0, 10.0)), ("level_range_deg", (10.0, -10.0)),
    ("ramp_rate_max_deg_s", 50.0), ("ramp_rate_max_deg_s", 0.0),
    ("doublet_amplitude_range_deg", (-1.0, 5.0)), ("sweep_frequency_range_hz", (0.0, 5.0)),
    ("sweep_frequency_range_hz", (0.1, 50.0)), ("sweep_amplitude_range_deg", (0.2, float("inf"))),
    ("hm_gain_range_inlbf_per_deg", (600.0, 0.0)), ("hm_offset_range_inlbf", (-20000.0, 0.0)),
    ("gust_probability", 2.0), ("gust_amplitude_max_inlbf", 20000.0), ("gust_duration_range_s", (0.0, 1.0)),
    ("hm_limit_inlbf", 0.0), ("hm_limit_inlbf", 25000.0),
]


@pytest.mark.parametrize("name, value", BAD_SETTINGS, ids=[f"{n}={v}" for n, v in BAD_SETTINGS])
def test_bad_generator_settings_raise_value_error_naming_the_setting(name, value):
    with pytest.raises(ValueError) as e:
        ScenarioGenerator(**{name: value})
    msg = str(e.value)
    assert f"ScenarioGenerator.{name}" in msg
    assert ALLOWED.search(msg), f"{msg!r} does not say what is allowed"


@pytest.mark.parametrize("seed", [-1, 1.5, "7", True])
def test_bad_seeds_raise(seed):
    with pytest.raises(ValueError, match="seed"):
        GEN.sample(seed)


# ---------------------------------------------------------------------------- smoke run
@pytest.mark.parametrize("kind", ["electrical_solid", "electrical_liquid", "lvdt_solid", "lvdt_liquid",
                                  "spring_rupture"])
def test_a_sampled_scenario_runs_through_simulate(kind):
    gen = ScenarioGenerator(duration_s=0.2, healthy_fraction=0.0, omf_kind_weights={kind: 1.0},
                            segment_duration_range_s=(0.05, 0.2), gust_duration_range_s=(0.05, 0.1),
                            gust_probability=1.0, hm_gain_range_inlbf_per_deg=(200.0, 600.0))
    s = gen.sample(11)
    params = s.plant_parameters()
    ts = params.values["frame_period_s"]
    cmd, hm = s.command_deg(ts), s.hinge_moment_inlbf(ts)
    assert cmd.shape == hm.shape == (100,) and np.any(hm != 0)
    res = simulate(params, cmd, hm, s.duration_s, decimation=50, failures=s.failures())
    healthy = simulate(params, cmd, hm, s.duration_s, decimation=50)
    assert np.all(np.isfinite(res.table)) and np.abs(res["surface_deg"]).max() < 30.0
    assert np.array_equal(res["command_deg"][-1:], cmd[-1:])  # the array reached the plant unchanged
    t, lane = res["time_s"], s.omf.lane
    before, after = t < s.omf.onset_s - 1e-9, t > s.omf.onset_s + 0.01
    assert np.array_equal(res.table[before], healthy.table[before])
    assert not np.allclose(res[f"servo_current_ma_{lane}"][after], healthy[f"servo_current_ma_{lane}"][after])


def test_scenario_mixture_draws_each_component_by_weight_and_round_trips():
    """A ScenarioMixture picks a component per seed (by weight, on a stream of its own) and returns that
    component's scenario of the same seed; it is deterministic, round-trips through EnvConfig's JSON, an
    env built on it flies scenarios of every component, and bad input names the field."""
    from hydro_env.config import EnvConfig
    from hydro_env.scenarios import ScenarioMixture
    from hydro_env.vector_env import ElevatorOMFVectorEnv
    a, b = ScenarioGenerator(), ScenarioGenerator(tolerance_scale=4.0, healthy_fraction=0.0)
    m = ScenarioMixture((a, b), (3.0, 1.0), ("default", "tolerance"))
    picks = [m.component(s) for s in range(4000)]
    assert abs(np.mean(picks) - 0.25) < 0.03  # weight 1 of 4
    for s in range(20):
        assert m.sample(s) == (a, b)[m.component(s)].sample(s) == m.sample(s)
    assert [sc.seed for sc in m.suite("x", 5)] == [sc.seed for sc in a.suite("x", 5)]
    assert ScenarioMixture((a,), (1.0,)).sample(3) == a.sample(3)
    assert ScenarioMixture((a, b), (0.0, 1.0)).component(11) == 1
    cfg = EnvConfig(scenario_generator=m)
    assert EnvConfig.from_json(cfg.to_json()) == cfg
    assert EnvConfig.from_dict(cfg.to_dict()).scenario_generator.names == ("default", "tolerance")
    env = ElevatorOMFVectorEnv(num_envs=16, config=cfg)
    env.reset(seed=0)
    seeds = [int(np.random.default_rng(i).integers(0, 2 ** 31 - 1)) for i in range(16)]  # reset(seed=0)'s draws
    assert [sc.fingerprint() for sc in env.batch.scenarios] == [m.sample(s).fingerprint() for s in seeds]
    assert {m.component(s) for s in seeds} == {0, 1}  # both components flown
    env.close()
    with pytest.raises(ValueError, match=r"ScenarioMixture.weights must be 2 numbers"):
        ScenarioMixture((a, b), (1.0,))
    with pytest.raises(ValueError, match=r"ScenarioMixture.weights must not all be zero"):
        ScenarioMixture((a, b), (0.0, 0.0))
    with pytest.raises(ValueError, match=r"ScenarioMixture.generators\[1\]"):
        ScenarioMixture((a, 3), (1.0, 1.0))
    with pytest.raises(ValueError, match=r"ScenarioMixture.generators\[0\].*unknown field 'nope'"):
        ScenarioMixture(({"nope": 1},), (1.0,))
    with pytest.raises(ValueError, match=r"ScenarioMixture.names"):
        ScenarioMixture((a, b), (1.0, 1.0), ("one",))


def test_healthy_twin_is_the_same_flight_without_its_omf():
    from hydro_env.scenarios import ScenarioGenerator
    sc = next(s for s in ScenarioGenerator(healthy_fraction=0.0).suite("twin", 3) if s.omf is not None)
    twin = sc.healthy_twin()
    assert twin.omf is None and sc.omf is not None  # the original is untouched (frozen)
    a, b = sc.to_dict(), twin.to_dict()
    assert {k for k in a if a[k] != b[k]} == {"omf"}
    assert twin.healthy_twin() == twin
