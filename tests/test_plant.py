"""Whole-plant tests: mass balance, determinism, divergence detection, parameter validation, API."""
import math

import numpy as np
import pytest

from hydro_env import PlantDivergedError, PlantParameters, calibrated, simulate, thesis_force_fight
from hydro_env.plant import kernel as K
from hydro_env.plant import layout as L


def _volumes(p, x, lane):
    o = lane * L.N_LANE_STATE
    a = p.lane[lane, L.LP_PISTON_AREA]
    return (p.lane[lane, L.LP_V01] + a * x[o + L.S_XP], p.lane[lane, L.LP_V02] - a * x[o + L.S_XP])


@pytest.mark.parametrize("seed", range(5))
def test_chamber_and_line_mass_balance(seed):
    """Flow in through the inlet check valve = flow out through the return check valve + external
    leakage + what the compressible volumes and the moving piston store (eq 3.10-3.12, 3.20-3.25)."""
    p = PlantParameters(calibrated())
    rng = np.random.default_rng(seed)
    x, d = p.initial_state()
    dx, aux, _work = K.new_work()
    beta = p.glob[L.GP_BULK_MODULUS]
    for lane in range(2):
        o = lane * L.N_LANE_STATE
        x[o + L.S_SPOOL_X] = rng.uniform(-0.02, 0.02)
        x[o + L.S_XP] = rng.uniform(-1.0, 1.5)
        x[o + L.S_VP] = rng.uniform(-3, 3)
        x[o + L.S_INLET_P] = rng.uniform(2500, 3000)
        x[o + L.S_RETURN_P] = rng.uniform(0, 150)  # anti-cavitation valves may open
        x[o + L.S_P1] = rng.uniform(0, 3000)
        x[o + L.S_P2] = rng.uniform(0, 3000)
    K.derivatives(x, d, p.lane, p.glob, 0.0, 0.0, dx, aux)
    for lane in range(2):
        o = lane * L.N_LANE_STATE
        v1, v2 = _volumes(p, x, lane)
        a = p.lane[lane, L.LP_PISTON_AREA]
        # what the compressible volumes store; the piston's dV1/dt + dV2/dt = a vp - a vp = 0 (through rod,
        # equal areas), each chamber's own term is checked below
        stored = (p.glob[L.GP_INLET_VOLUME] * dx[o + L.S_INLET_P] + p.glob[L.GP_RETURN_VOLUME] * dx[o + L.S_RETURN_P]
                  + v1 * dx[o + L.S_P1] + v2 * dx[o + L.S_P2]) / beta
        net = aux[L.A_SUPPLY_FLOW + lane] - aux[L.A_RETURN_FLOW + lane] - aux[L.A_EXT_LEAK_FLOW + lane]
        assert stored == pytest.approx(net, rel=1e-9, abs=1e-9)
    # each chamber's displacement term: only dV/dt depends on the piston speed, so a speed change dv
    # moves dP1/dt by -beta a dv / V1 (chamber 1 grows with xp) and dP2/dt by +beta a dv / V2
    dv = 0.5
    for lane in range(2):
        o = lane * L.N_LANE_STATE
        x2 = x.copy()
        x2[o + L.S_VP] += dv
        dx2, aux2, _ = K.new_work()
        K.derivatives(x2, d, p.lane, p.glob, 0.0, 0.0, dx2, aux2)
        v1, v2 = _volumes(p, x, lane)
        a = p.lane[lane, L.LP_PISTON_AREA]
        assert dx2[o + L.S_P1] - dx[o + L.S_P1] == pytest.approx(-beta * a * dv / v1, rel=1e-6)
        assert dx2[o + L.S_P2] - dx[o + L.S_P2] == pytest.approx(beta * a * dv / v2, rel=1e-6)
        other = (1 - lane) * L.N_LANE_STATE
        assert dx2[other + L.S_P1] == dx[other + L.S_P1]  # the other actuator's chambers do not see it


def test_determinism():
    p = PlantParameters(thesis_force_fight())
    cmd = lambda t: 10 * np.sin(2 * np.pi * 0.7 * t)  # noqa: E731
    a = simulate(p, cmd, -3000.0, 0.3, decimation=7)
    b = simulate(p, cmd, -3000.0, 0.3, decimation=7)
    assert np.array_equal(a.table, b.table)
    assert np.array_equal(a.final_state, b.final_state)


def test_continuation_equals_one_run():
    p = PlantParameters(calibrated())
    whole = simulate(p, 5.0, 0.0, 0.2, decimation=200)
    first = simulate(p, 5.0, 0.0, 0.1, decimation=200)
    second = simulate(p, 5.0, 0.0, 0.1, decimation=200, state=(first.final_state, first.final_memory))
    assert np.array_equal(np.concatenate([first.table, second.table]), whole.table)


def test_divergence_is_detected_with_state_name_and_time():
    p = PlantParameters(calibrated())
    x, d = p.initial_state()
    x[L.S_P1] = np.nan
    with pytest.raises(ValueError, match=r"chamber1_pressure_psi\[lane1\]' is not finite"):
        simulate(p, 0.0, 0.0, 0.01, state=(x, d))
    # a numerically unstable integration (stiff chambers far beyond the step's stability limit, or a
    # step far too large) is caught and named, with the time
    for bad in ({"bulk_modulus_psi": 1e8}, {"bulk_modulus_psi": 1e7, "inlet_line_volume_in3": 0.1}):
        with pytest.raises(PlantDivergedError, match=r"state '\w+\[lane\d\]' = .* at t = 0\.\d{4} s"):
            simulate(PlantParameters(calibrated(), **bad), 15.0, 0.0, 0.5)


def test_signals_are_named_and_consistent():
    res = simulate(PlantParameters(calibrated()), 15.0, 0.0, 1.0, decimation=100)
    assert res["time_s"][1] - res["time_s"][0] == pytest.approx(1e-3)
    ff = res["load_lbf_1"] - res["load_lbf_2"]
    assert np.allclose(ff, res["force_fight_lbf"])
    assert res["surface_deg"][-1] == pytest.approx(15.0, abs=0.5)
    assert res["ram_position_in_1"][-1] < -0.9  # +15 deg (TE down) retracts the rams (Fig 3-7)
    assert np.all(np.abs(res["commanded_current_ma_1"]) <= 8.0 + 1e-12)
    assert res["supply_flow_in3_s_1"].max() > 1.0  # a moving ram draws supply flow
    with pytest.raises(KeyError, match="unknown signal"):
        res["nope"]


@pytest.mark.parametrize("kwargs,match", [
    ({"chamber1_neutral_volume_in3": (-1.0, 3.6)}, "chamber1_neutral_volume_in3"),
    ({"bulk_modulus_psi": 0.0}, r"bulk_modulus_psi.*allowed range \(0.0, inf\]"),
    ({"command_min_deg": 20.0}, "command_min_deg"),
    ({"stroke_min_in": 0.5}, "stroke_min_in"),
    ({"substep_s": 3e-5}, "substep_s"),
    ({"piston_area_in2": 2.0}, "piston_area_in2"),
    ({"integrator": "euler"}, "integrator"),
    ({"no_such_parameter": 1.0}, "no_such_parameter"),
    ({"hinge_distance_in": (13.0, 30.0)}, "kinematics of actuator 2"),
    ({"friction_lbf": (150.0, float("nan"))}, "friction_lbf"),
    # one pass over every parameter, types included: the named ValueError, never a TypeError or a late divergence
    ({"spool_overlap_in": float("nan")}, r"parameter 'spool_overlap_in' must be a finite number in \[-1.0, 1.0\], got nan"),
    ({"spool_overlap_in": 0.3}, r"parameter 'spool_overlap_in' = 0.3 is outside the allowed range \[-0.25, 0.25\]"),
    ({"command_max_deg": float("inf")}, r"parameter 'command_max_deg' must be a finite number in \[-90.0, 90.0\]"),
    ({"command_min_deg": -float("inf")}, r"parameter 'command_min_deg' must be a finite number in \[-90.0, 90.0\]"),
    ({"command_max_deg": "15"}, r"parameter 'command_max_deg' must be a finite number in \[-90.0, 90.0\], got '15'"),
    ({"substep_s": (1e-5, 1e-5)}, r"parameter 'substep_s' must be a finite number in \(0.0, inf\], got \(1e-05"),
    ({"substep_s": True}, r"parameter 'substep_s' must be a finite number"),
    ({"leak_areas_in2": (1e-6,) * 4 + ("x",)}, r"parameter 'leak_areas_in2'\[4\] must be a finite number in \[0.0, inf\]"),
    ({"leak_areas_in2": (1e-6,) * 4}, r"parameter 'leak_areas_in2' needs 5 values"),
    ({"friction_lbf": 150.0}, r"parameter 'friction_lbf' is per actuator: give a pair \(actuator 1, actuator 2\)"),
    ({"friction_lbf": (150.0, "a")}, r"parameter 'friction_lbf' \(actuator 2\) must be a finite number in \[0.0, inf\]"),
    ({"integrator": 3}, r"parameter 'integrator' = 3 is not allowed; allowed: \['symplectic_euler'"),
])
def test_parameter_validation_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PlantParameters(**kwargs)


def test_parameter_lists_are_pairs():
    p = PlantParameters(friction_lbf=[140.0, 150.0], leak_areas_in2=np.full(5, 1e-6))
    assert p.values["friction_lbf"] == (140.0, 150.0) and p.values["leak_areas_in2"] == (1e-6,) * 5


def test_omf_and_durations_are_checked_before_any_allocation():
    from hydro_env import OMF
    from hydro_env.scenarios import Scenario, ScenarioGenerator
    with pytest.raises(ValueError, match=r"OMF\.lane must be an integer in \[1, 2\], got 1.0"):
        OMF("electrical_solid", lane=1.0)
    with pytest.raises(ValueError, match=r"OMF\.frequency_hz must be a finite number in \(0.0, 250.0\], got '3'"):
        OMF("electrical_solid", frequency_hz="3")
    p = PlantParameters()
    with pytest.raises(ValueError, match=r"duration_s = 1000000000.0 is outside the allowed range \(0.0, 3600.0\]"):
        simulate(p, 0.0, 0.0, 1e9)
    with pytest.raises(ValueError, match=r"would record 150,000,000 samples x 37 signals .*raise decimation"):
        simulate(p, 0.0, 0.0, 3000.0, decimation=2)
    with pytest.raises(ValueError, match=r"passivations: lane must be an integer in \[1, 2\], got 1.0"):
        simulate(p, 0.0, 0.0, 0.01, passivations={1.0: 0.0})
    with pytest.raises(ValueError, match=r"duration_s = 1000000000000000.0 is outside the allowed range"):
        Scenario(duration_s=1e15)
    with pytest.raises(ValueError, match=r"ScenarioGenerator.duration_s = 5000.0 is outside the allowed range"):
        ScenarioGenerator(duration_s=5000.0)


def test_bad_simulation_inputs():
    p = PlantParameters()
    with pytest.raises(ValueError, match="command_deg contains non-finite"):
        simulate(p, lambda t: np.full_like(t, np.nan), 0.0, 0.01)
    with pytest.raises(ValueError, match="decimation"):
        simulate(p, 0.0, 0.0, 0.01, decimation=0)
    with pytest.raises(ValueError, match="hinge_moment_inlbf must be"):
        simulate(p, 0.0, np.zeros(3), 0.01)
    with pytest.raises(ValueError, match="duration_s"):
        simulate(p, 0.0, 0.0, -1.0)


def test_force_fight_set_is_ff_gen():
    ff = PlantParameters(thesis_force_fight())
    assert ff.values["lvdt_gain"] == (1.01, 0.99)
    assert ff.values["neutral_length_in"] == (12.1, 11.9)
    assert ff.values["piston_area_in2"] == pytest.approx((2.02, 1.98))
    assert ff.values["lug_stiffness_inlbf_per_rad"] == pytest.approx((1.575e6, 1.425e6))
    # each actuator's neutral angle from its own geometry; the computer keeps the nominal one
    th01 = math.acos((13.1 ** 2 + 4.1 ** 2 - 12.1 ** 2) / (2 * 13.1 * 4.1))
    assert ff.lane[0, L.LP_NEUTRAL_ANGLE] == pytest.approx(th01)
    assert ff.glob[L.GP_THETA0_NOM] == pytest.approx(math.acos((13 ** 2 + 4 ** 2 - 12 ** 2) / (2 * 13 * 4)))
