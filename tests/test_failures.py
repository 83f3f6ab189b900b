"""Failures (thesis 4.3), mode-select valve (2.3) and the online fatigue model inside the plant loop."""
import math

import numpy as np
import pytest

from hydro_env import OMF, PlantParameters, calibrated, simulate
from hydro_env import fatigue as F
from hydro_env.plant.failures import wave

P = PlantParameters(calibrated())
ONSET = 0.2


def _run(failures=(), **kw):
    kw.setdefault("decimation", 20)
    return simulate(P, kw.pop("command_deg", 2.0), 0.0, kw.pop("duration_s", 0.5), failures=failures, **kw)


HEALTHY = _run()


@pytest.mark.parametrize("omf", [
    OMF("electrical_solid", 1, ONSET, 7.0, 100.0, "square"),
    OMF("electrical_liquid", 2, ONSET, 13.0, 1.5, "sine", 0.3),
    OMF("lvdt_solid", 1, ONSET, 3.0, 0.02, "triangle"),
    OMF("lvdt_liquid", 2, ONSET, 5.0, 0.01, "sine"),
    OMF("spring_rupture", 1, ONSET, 1.0, 0.0),
])
def test_nothing_changes_before_the_onset(omf):
    res = _run([omf])
    t = res["time_s"]
    before = t < ONSET - 1e-9
    assert np.array_equal(res.table[before], HEALTHY.table[before])
    after = t > ONSET + 0.05
    assert not np.allclose(res.table[after], HEALTHY.table[after])


def test_electrical_solid_replaces_the_coil_current():
    res = _run([OMF("electrical_solid", 1, ONSET, 7.0, 100.0, "square")])
    t = res["time_s"]
    after = t >= ONSET
    expect = np.clip([100.0 * wave(tt, ONSET, 7.0, 0.0, 0) for tt in t[after]], -8.0, 8.0)
    assert np.array_equal(res["coil_current_ma_1"][after], expect)
    # the other lane's coil still carries its own servo-amplifier current
    assert np.array_equal(res["coil_current_ma_2"], res["servo_current_ma_2"])


def test_electrical_liquid_adds_to_the_normal_current():
    res = _run([OMF("electrical_liquid", 2, ONSET, 13.0, 1.5, "sine", 0.3)])
    t = res["time_s"]
    after = t >= ONSET
    expect = np.clip(res["servo_current_ma_2"][after]
                     + 1.5 * np.array([wave(tt, ONSET, 13.0, 0.3, 1) for tt in t[after]]), -8, 8)
    assert np.allclose(res["coil_current_ma_2"][after], expect, rtol=0, atol=1e-12)
    assert np.array_equal(res["coil_current_ma_1"], res["servo_current_ma_1"])


@pytest.mark.parametrize("kind", ["lvdt_solid", "lvdt_liquid"])
def test_lvdt_failures_corrupt_the_sampled_position(kind):
    amp, f = 0.02, 3.0
    res = _run([OMF(kind, 1, ONSET, f, amp, "triangle")], decimation=200)  # one row per 2 ms frame
    t = res["time_s"]
    after = t >= ONSET
    w = amp * np.array([wave(tt, ONSET, f, 0.0, 2) for tt in t[after]])
    # rows are recorded at the frame start, right after the ADC sample was taken
    if kind == "lvdt_solid":
        assert np.allclose(res["lvdt_in_1"][after], w, atol=1e-15)
    else:
        assert np.allclose(res["lvdt_in_1"][after], res["lvdt_sensor_in_1"][after] + w, atol=1e-12)
    assert np.allclose(res["lvdt_in_2"], res["lvdt_sensor_in_2"], atol=1e-15)  # the other lane reads true


def test_spring_rupture_makes_the_lane_oscillate_against_its_stops():
    res = simulate(P, 0.0, 0.0, 1.0, decimation=100, failures=[OMF("spring_rupture", 1, 0.3)])
    t = res["time_s"]
    after = t > 0.35
    stop = P.values["spool_stop_in"]
    assert res["spool_position_in_1"][after].max() == pytest.approx(stop)
    assert res["spool_position_in_1"][after].min() == pytest.approx(-stop)
    assert np.ptp(res["load_lbf_1"][after]) > 2000.0  # an OMF: a cyclic force-fight
    assert np.abs(res["spool_position_in_2"][after]).max() < stop  # the healthy valve stays off its stops


def test_waveforms():
    assert wave(0.01, 0.0, 10.0, 0.0, 0) == 1.0 and wave(0.06, 0.0, 10.0, 0.0, 0) == -1.0
    assert wave(0.025, 0.0, 10.0, 0.0, 1) == pytest.approx(1.0)
    assert wave(0.025, 0.0, 10.0, 0.0, 2) == pytest.approx(1.0)
    assert wave(0.075, 0.0, 10.0, 0.0, 2) == pytest.approx(-1.0)
    assert wave(0.05, 0.0, 10.0, 0.0, 2) == pytest.approx(0.0, abs=1e-12)
    assert wave(0.0, 0.0, 10.0, math.pi / 2, 1) == pytest.approx(1.0)  # phase


def test_bad_failure_inputs():
    with pytest.raises(ValueError, match="kind"):
        OMF("flutter", 1)
    with pytest.raises(ValueError, match="lane"):
        OMF("electrical_solid", 3)
    with pytest.raises(ValueError, match="frequency_hz"):
        OMF("electrical_solid", 1, 0.0, 0.0)
    with pytest.raises(ValueError, match="amplitude"):
        OMF("electrical_solid", 1, 0.0, 1.0, float("nan"))
    with pytest.raises(ValueError, match="waveform"):
        OMF("electrical_solid", 1, 0.0, 1.0, 1.0, "sawtooth")
    # the one check of an OMF (hydro_env/scenarios/omf.py): the limits a scenario's OMF has too
    with pytest.raises(ValueError, match=r"OMF\.amplitude \(in\) = 100.0 is outside the allowed range \[0.0, 2.0\]"):
        OMF("lvdt_solid", 1)  # the default 100 is an electrical amplitude (mA)
    with pytest.raises(ValueError, match=r"OMF\.frequency_hz = 300.0 is outside the allowed range \(0.0, 250.0\]"):
        OMF("electrical_solid", 1, 0.0, 300.0)
    with pytest.raises(ValueError, match=r"omf\.onset_s = 5.0 is outside the allowed range \[0.0, 2.0\]"):
        OMF("electrical_solid", 1, 5.0).within(2.0, "omf")
    with pytest.raises(ValueError, match="one OMF per lane"):
        simulate(P, 0.0, 0.0, 0.01, failures=[OMF("electrical_solid", 1), OMF("lvdt_solid", 1, amplitude=0.02)])
    with pytest.raises(ValueError, match="passivations"):
        simulate(P, 0.0, 0.0, 0.01, passivations={3: 0.1})


# ---------------------------------------------------------------- mode-select valve
@pytest.mark.parametrize("lane", [1, 2])
def test_passivating_a_healthy_lane_at_rest_keeps_the_surface(lane):
    res = simulate(P, 5.0, 0.0, 2.0, decimation=200, passivations={lane: 0.8})
    t = res["time_s"]
    before = res["surface_deg"][np.searchsorted(t, 0.79)]
    after = res["surface_deg"][t > 0.8]
    assert np.max(np.abs(after - before)) < 0.1
    assert res[f"mode_select_{lane}"][-1] == 1.0
    assert np.all(res[f"coil_current_ma_{lane}"][t >= 0.8] == 0.0)  # coil de-energised, latched


def test_damped_actuator_resists_as_its_orifice_says():
    """Lane 1 damped from t = 0, lane 2 drives a 10 deg/s ramp: lane 1's pressure difference is the
    flow Ap*v through the damping orifice in parallel with the internal leakage (eq 3.9)."""
    res = simulate(P, lambda t: np.clip(10 * (t - 0.3), 0, 8), 0.0, 1.2, decimation=100, passivations={1: 0.0})
    t = res["time_s"]
    sel = (t > 0.5) & (t < 0.9)
    v = np.gradient(res["ram_position_in_1"], t)[sel]
    dp = (res["chamber1_pressure_psi_1"] - res["chamber2_pressure_psi_1"])[sel]
    g = P.values
    k = g["orifice_cd"] * math.sqrt(2 / 8.965e-5)
    area = g["damping_orifice_area_in2"] + g["internal_leak_area_in2"]
    q = -g["piston_area_in2"][0] * v  # flow from chamber 1 to chamber 2 (a retracting ram shrinks chamber 1)
    predicted = np.sign(q) * (q / (k * area)) ** 2
    assert np.mean(np.abs(v)) > 0.5  # the ramp really moves the damped ram
    assert np.mean(dp) == pytest.approx(np.mean(predicted), rel=0.05)


# ---------------------------------------------------------------- fatigue in the loop
def test_online_miner_damage_matches_the_cycle_count():
    """A 2 Hz electrical OMF: the online rainflow/Miner damage at the lug equals n cycles at the
    steady peak tension (R = 0): n * SF / N(S)."""
    f = 2.0
    res = simulate(P, 0.0, 0.0, 5.0, decimation=10, failures=[OMF("electrical_solid", 1, 0.0, f, 100.0)],
                   fatigue=True)
    dmg = res.damage(close_residue=True)
    t = res["time_s"]
    steady = t > 1.0
    s_ksi = res["load_lbf_1"][steady].max() / 0.2 / 1e3
    (_rc, _rp), (lug_curve, _lp) = F.thesis_rupture_points()
    n_per_cycle = F.cycles_to_failure(lug_curve, s_ksi, 0.0)
    expected = 5.0 * f * 4.0 / n_per_cycle
    assert dmg["lug_1"] == pytest.approx(expected, rel=0.1)
    assert dmg["rod_1"] < 1e-9  # the rod is far below its curve (thesis Fig 4-28)
    healthy = simulate(P, 0.0, 0.0, 1.0, fatigue=True).damage(close_residue=True)
    assert max(healthy.values()) < 1e-12


def test_fatigue_summary_agrees_with_the_thesis_bands():
    """A 100 mA square electrical OMF spends the flight's lug budget at 1 Hz (inside the thesis's
    0.3 .. 13 Hz band) and not at 30 Hz (between the bands); the rod never (Fig 4-28)."""
    out = {}
    for f in (1.0, 30.0):
        res = simulate(P, 0.0, 0.0, 3.0, decimation=50, failures=[OMF("electrical_solid", 1, 0.0, f, 100.0)],
                       fatigue=True)
        out[f] = res.fatigue_summary()
    assert out[1.0]["lug_1"]["flight_budget_used_at_this_rate"] > 1.0
    assert out[30.0]["lug_1"]["flight_budget_used_at_this_rate"] < 0.5
    assert out[1.0]["rod_1"]["flight_budget_used_at_this_rate"] < 1e-6
    s = out[1.0]["lug_1"]
    assert s["budget_used"] == pytest.approx(s["damage"] / 0.10)
