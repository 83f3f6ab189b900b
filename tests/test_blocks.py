"""Unit tests of single blocks of the thesis model (chapter 3)."""
import math

import numpy as np
import pytest

from hydro_env import PlantParameters, calibrated
from hydro_env.plant import kernel as K
from hydro_env.plant import layout as L
from hydro_env.plant.cylinder import end_stop_force_lbf, friction_force_lbf
from hydro_env.plant.ehsv import slot_area_in2, spool_flows, torque_motor_gain_inlb_per_ma
from hydro_env.plant.electronics import first_order_rate, pid_step, ram_command_in, rate_limit
from hydro_env.plant.orifice import orifice_flow_in3_s
from hydro_env.plant.surface import (backlash_output, kinematics_lookup, natural_frequency_hz, real_kinematics,
                                     series_stiffness, surface_torques)
from hydro_env.plant.valves import check_valve_discharge_coefficient, check_valve_flow_in3_s, inverse_ramp_width

K_RHO = math.sqrt(2.0 / 8.965e-5)


def _orifice(cd, area, dp, p_tr):
    """orifice_flow_in3_s with its precomputed sqrt(p_tr) and 1/p_tr (as layout.GP_SQRT_/GP_INV_P_TRANSITION)."""
    return orifice_flow_in3_s(cd, area, dp, K_RHO, p_tr, math.sqrt(p_tr), 1.0 / p_tr)


# ---------------------------------------------------------------- valves and orifices (eq 3.9, Fig 3-16)
def test_check_valve_discharge_law():
    pc, cdm = 5.0, 0.67
    ratio = inverse_ramp_width(pc, 2.0)
    assert check_valve_discharge_coefficient(4.9, pc, cdm, ratio) == 0.0
    assert check_valve_discharge_coefficient(5.0, pc, cdm, ratio) == 0.0
    assert check_valve_discharge_coefficient(7.5, pc, cdm, ratio) == pytest.approx(0.335)
    assert check_valve_discharge_coefficient(10.0, pc, cdm, ratio) == pytest.approx(0.67)
    assert check_valve_discharge_coefficient(1000.0, pc, cdm, ratio) == pytest.approx(0.67)
    # fully open: Bernoulli, eq 3.9
    q = check_valve_flow_in3_s(0.003, 3000.0, 2900.0, pc, cdm, ratio, K_RHO)
    assert q == pytest.approx(0.67 * 0.003 * math.sqrt(2 * 100.0 / 8.965e-5), rel=1e-12)
    # no reverse flow, continuous at cracking
    assert check_valve_flow_in3_s(0.003, 2900.0, 3000.0, pc, cdm, ratio, K_RHO) == 0.0
    assert check_valve_flow_in3_s(0.003, 105.0 + 1e-9, 100.0, pc, cdm, ratio, K_RHO) < 1e-9


def test_orifice_regularisation():
    cd, a, ptr = 0.67, 1e-3, 1.0
    k = cd * a * K_RHO
    # exact square-root law above the transition pressure
    for dp in (1.0, 3.0, 1450.0):
        assert _orifice(cd, a, dp, ptr) == pytest.approx(k * math.sqrt(dp), rel=1e-14)
    assert _orifice(cd, a, -1450.0, ptr) == pytest.approx(-k * math.sqrt(1450.0))  # odd
    assert _orifice(cd, a, 0.0, ptr) == 0.0
    # finite laminar slope at zero, 1.25 k / sqrt(ptr)
    h = 1e-7
    slope0 = (_orifice(cd, a, h, ptr) - _orifice(cd, a, -h, ptr)) / (2 * h)
    assert slope0 == pytest.approx(1.25 * k / math.sqrt(ptr), rel=1e-6)
    # C1 at the transition: value and slope continuous
    for p_tr in (1.0, 4.0):
        lo = _orifice(cd, a, p_tr - 1e-9, p_tr)
        hi = _orifice(cd, a, p_tr + 1e-9, p_tr)
        assert lo == pytest.approx(hi, rel=1e-7)
        s_lo = (_orifice(cd, a, p_tr - 1e-6, p_tr) - _orifice(cd, a, p_tr - 2e-6, p_tr)) / 1e-6
        s_hi = (_orifice(cd, a, p_tr + 2e-6, p_tr) - _orifice(cd, a, p_tr + 1e-6, p_tr)) / 1e-6
        assert s_lo == pytest.approx(s_hi, rel=1e-4)
    # monotone in dp
    dps = np.linspace(-50, 50, 1001)
    qs = np.array([_orifice(cd, a, dp, ptr) for dp in dps])
    assert np.all(np.diff(qs) > 0)


def test_spool_lands_and_mass_balance_of_the_valve():
    # overlap: no slot opens below Xov
    assert slot_area_in2(4e-4, 5e-4, 0.25, 0.15) == 0.0
    assert slot_area_in2(1e-3, 5e-4, 0.25, 0.15) == pytest.approx(0.15 * 5e-4)
    assert slot_area_in2(1.0, 5e-4, 0.25, 0.15) == pytest.approx(0.15 * 0.25)
    args = (5e-4, 0.25, 0.15, 1e-6, 1e-6, 1e-6, 1e-6, 1e-4, 0.67, K_RHO, 1.0, 1.0, 1.0, 1.0)  # p_tr, sqrt, 1/p_tr, port open
    q1, q2, qs, qt = spool_flows(0.01, 3000.0, 100.0, 1500.0, 1200.0, *args)
    assert q1 > 0 and q2 > 0  # xv > 0: Ps -> P1, P2 -> Pt
    # what enters the valve leaves it: Qs = Q1 + Qt - Q2 (Qt includes Q2 and path 5)
    assert qs - qt == pytest.approx(q1 - q2, rel=1e-12)
    q1n, q2n, _, _ = spool_flows(-0.01, 3000.0, 100.0, 1500.0, 1200.0, *args)
    assert q1n < 0 and q2n < 0


# ---------------------------------------------------------------- EHSV (eq 3.13-3.15)
def test_torque_motor_and_static_spool_stroke():
    kt = torque_motor_gain_inlb_per_ma(0.15, 0.001, 1e4, 300.0)
    assert kt == pytest.approx(79.74, rel=1e-4)
    p = PlantParameters()
    # steady state of eq 3.13 with theta = 0: xv = Kt*i / ((r+b)*Kf) = 0.0194 in at 8 mA
    xv = kt * 8.0 / ((0.5 + 0.2) * 4.7e4)
    assert xv == pytest.approx(0.0194, abs=1e-4)
    assert p.whp_hz == pytest.approx(79.8, abs=0.05)


# ---------------------------------------------------------------- kinematics (eq 3.8, 3.37-3.38)
@pytest.mark.parametrize("cmd_deg", [-25.0, -10.0, -0.3, 0.0, 2.0, 15.0])
def test_kinematics_forward_inverse(cmd_deg):
    l0, c, r = 12.0, 13.0, 4.0
    th0 = math.acos((c * c + r * r - l0 * l0) / (2 * c * r))
    xp = ram_command_in(cmd_deg, l0, c, r, th0)
    theta_p, arm = real_kinematics(xp, l0, c, r, th0)
    # the position loop inverts the real kinematics exactly; sign inversion of Fig 3-7
    assert -math.degrees(theta_p) == pytest.approx(cmd_deg, abs=1e-9)
    # arm = dL/dtheta
    h = 1e-6
    dl = ram_command_in(cmd_deg - math.degrees(h), l0, c, r, th0) - ram_command_in(cmd_deg + math.degrees(h), l0, c,
                                                                                    r, th0)
    assert arm == pytest.approx(dl / (2 * h), rel=1e-5)


def test_kinematics_table_matches_law_of_cosines():
    p = PlantParameters()
    rng = np.random.default_rng(0)
    for xp in rng.uniform(-1.5, 2.0, 200):
        th, inv_arm, k_chain = kinematics_lookup(p.kin, 0, xp, p.glob[L.GP_KIN_X0], p.glob[L.GP_KIN_INV_H])
        th_e, arm_e = real_kinematics(xp, 12.0, 13.0, 4.0, p.lane[0, L.LP_NEUTRAL_ANGLE])
        assert abs(th - th_e) < 1e-8
        assert abs(1.0 / inv_arm - arm_e) < 1e-6
        assert k_chain == pytest.approx(series_stiffness(1.5e6, 2e5, arm_e), rel=1e-6)
    # largest horn arm ~4 in near 5 deg (Fig 4-4)
    xs = np.linspace(-1.0, 1.7, 2000)
    arms = [real_kinematics(x, 12.0, 13.0, 4.0, p.lane[0, L.LP_NEUTRAL_ANGLE])[1] for x in xs]
    assert max(arms) == pytest.approx(4.0, abs=0.01)


# ---------------------------------------------------------------- surface (eq 3.28-3.36, backlash)
def test_backlash_play_operator():
    h = 0.5
    out = 0.0
    seq = [0.2, 0.5, 0.8, 0.6, 0.0, -0.4, -0.2, 0.4]
    expect = [0.0, 0.0, 0.3, 0.3, 0.3, 0.1, 0.1, 0.1]
    for x, e in zip(seq, expect):
        out = backlash_output(x, out, h)
        assert out == pytest.approx(e)
    # zero width follows the input exactly
    assert backlash_output(0.123, 0.0, 0.0) == 0.123


def test_surface_torques_equilibrium_and_series_stiffness():
    k1 = k2 = kstr = 1.5e6
    ts, t1, t2, t = surface_torques(0.001, 0.003, 0.002, k1, k2, kstr)
    assert t == pytest.approx(t1 + t2)  # eq 3.31
    # eq 3.33 closed form
    assert t1 == pytest.approx((k1 * kstr * (0.003 - 0.001) + k1 * k2 * (0.003 - 0.002)) / (kstr + k1 + k2))
    assert series_stiffness(1.5e6, 2e5, 4.0) == pytest.approx(1.0 / (1 / 1.5e6 + 1 / (2e5 * 16)))
    assert series_stiffness(1.5e6, 0.0, 4.0) == 1.5e6
    assert natural_frequency_hz(1.5e6, 1.5e6, 1.5e6, 8.0) == pytest.approx(56.27, abs=0.01)  # eq 4.2-4.5


# ---------------------------------------------------------------- piston (eq 3.26-3.27)
def test_friction_and_end_stops():
    assert friction_force_lbf(1.0, 150.0, 1.0 / 0.005) == 150.0
    assert friction_force_lbf(-1.0, 150.0, 1.0 / 0.005) == -150.0
    assert friction_force_lbf(0.0025, 150.0, 1.0 / 0.005) == pytest.approx(75.0)
    assert end_stop_force_lbf(1.0, 0.0, 2.0, -1.5, 1e9, 0.0) == 0.0
    assert end_stop_force_lbf(2.001, 0.0, 2.0, -1.5, 1e9, 0.0) == pytest.approx(-1e6)
    assert end_stop_force_lbf(-1.501, 0.0, 2.0, -1.5, 1e9, 0.0) == pytest.approx(1e6)
    # the damper never pulls the piston into the stop
    assert end_stop_force_lbf(2.0000001, -10.0, 2.0, -1.5, 1e9, 2.7e4) == 0.0


# ---------------------------------------------------------------- electronics (3.2.1)
def test_rate_limiter():
    ts = 0.002
    y = 0.0
    for _ in range(100):
        y = rate_limit(15.0, y, 40.0, ts)
    assert y == pytest.approx(8.0)  # 40 deg/s * 0.2 s
    for _ in range(200):
        y = rate_limit(15.0, y, 40.0, ts)
    assert y == 15.0
    assert rate_limit(15.0 + 1e-3, 15.0, 40.0, ts) == pytest.approx(15.0 + 1e-3)  # small moves pass


def test_pid_anti_windup_and_limits():
    integ = 0.0
    for _ in range(1000):
        u, integ = pid_step(0.01, 0.01, integ, 30.0, 0.5, 0.4, 0.5, 8.0, 0.002, 0.0, 1.0)
    assert integ == pytest.approx(0.5)  # integral path clamped
    assert u == pytest.approx(30.0 * 0.01 + 0.5)
    u, _ = pid_step(1.0, 1.0, 0.5, 30.0, 0.5, 0.4, 0.5, 8.0, 0.002, 0.0, 1.0)
    assert u == 8.0  # output clamped
    u, _ = pid_step(-1.0, -1.0, -0.5, 30.0, 0.5, 0.4, 0.5, 8.0, 0.002, 0.0, 1.0)
    assert u == -8.0
    # the two readings of Ki, Kd (docs/validation.md)
    u0, i0 = pid_step(0.01, 0.0, 0.0, 30.0, 0.5, 0.4, 0.5, 8.0, 0.002, 0.0, 1.0)
    assert i0 == pytest.approx(0.005) and u0 == pytest.approx(0.3 + 0.005 + 0.004)
    u1, i1 = pid_step(0.01, 0.0, 0.0, 30.0, 0.5, 0.4, 0.5, 8.0, 0.002, 1.0, 1.0)
    assert i1 == pytest.approx(0.5 * 0.002 * 0.01) and u1 == pytest.approx(min(0.3 + 1e-5 + 2.0, 8.0))
    # the calibration gain multiplies the output before the current limit
    u2, _ = pid_step(0.01, 0.0, 0.0, 30.0, 0.5, 0.4, 0.5, 8.0, 0.002, 0.0, 1.4)
    assert u2 == pytest.approx(1.4 * u0)


def test_first_order_filters_corner():
    # servo-amp / LVDT: unit-gain first order at 100 Hz; exact discrete solution of a step
    wc = 2 * math.pi * 100.0
    y, dt = 0.0, 1e-6
    for _ in range(int(round(1.0 / wc / dt))):  # one time constant
        y += dt * first_order_rate(1.0, y, wc)
    assert y == pytest.approx(1 - math.exp(-1), abs=1e-3)


def test_servo_amp_and_lvdt_in_the_loop():
    """At rest with a held DAC current the servo current settles to Tol_SA * current; the LVDT
    sample is Tol_LVDT * ram + bias."""
    p = PlantParameters(calibrated(), servo_amp_gain=(1.025, 0.975), lvdt_gain=(1.01, 0.99),
                        lvdt_null_bias_in=(0.001, -0.002))
    x, d = p.initial_state()
    x[L.S_XP] = 0.1
    x[L.S_LVDT] = 0.1
    dx, aux, work = K.new_work()
    K.computer_frame(x, d, p.lane, p.glob, 0.0)
    assert d[L.D_LANE0 + L.DL_LVDT_SAMPLE] == pytest.approx(1.01 * 0.1 + 0.001)
    d[L.D_LANE0 + L.DL_DAC_CURRENT] = 2.0
    d[L.D_LANE0 + L.N_LANE_DISC + L.DL_DAC_CURRENT] = -2.0
    K.derivatives(x, d, p.lane, p.glob, 0.0, 0.0, dx, aux)
    wc = 2 * math.pi * 100.0
    assert dx[L.S_CURRENT] == pytest.approx(1.025 * 2.0 * wc)
    assert dx[L.N_LANE_STATE + L.S_CURRENT] == pytest.approx(-0.975 * 2.0 * wc)
