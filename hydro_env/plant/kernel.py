"""Derivative assembly, fixed-step integrator and the 500 Hz frame loop of one plant.

Pure functions over explicit arrays (layout.py). Per 2 ms computer frame: sample the LVDTs (ADC),
run the command path and both PIDs, hold the currents (DAC), then integrate the continuous plant
over ``substeps`` fixed sub-steps. After every frame the state is checked for non-finite values.
"""
import math

import numpy as np
from numba import njit, prange

from . import layout as L
from .cylinder import (chamber_pressure_rate_psi_s, chamber_volumes_in3, end_stop_force_lbf,
                       friction_force_lbf, inverse_chamber_volumes_per_in3, piston_acceleration)
from .ehsv import armature_acceleration, pilot_stage_jerk, spool_flows
from .electronics import clamp, first_order_rate, pid_step, ram_command_in, rate_limit
from .failures import coil_current_and_feedback_spring, lvdt_sample_with_failure, mode_select_position
from ..fatigue import rainflow_push_array
from .orifice import orifice_flow_in3_s
from .supply import supply_pressure_rate_psi_s
from .simd import (WIDTH, any_plant, block_rows_view, ld, ld2, plant_value, plant_view, select, splat, st, view_column,
                   with_plant_value)
from .surface import backlash_output, kinematics_at, refit_kinematics, surface_acceleration, surface_torques
from .valves import check_valve_flow_in3_s, line_pressure_rate_psi_s


def _derivatives(x, d, lp, gp, t, hinge_moment, dx, aux):
    """dx/dt of the whole two-lane plant at time t; also fills ``aux`` (loads, flows, angles).

    Generic (simd.py): x, d, dx, aux per-plant arrays and t, hinge_moment floats for one plant, or
    blocks and F64x8 vectors for eight plants at once; the same statements, the same bits."""
    k_rho = ld(gp, L.GP_SQRT_2_RHO)
    p_tr = ld(gp, L.GP_P_TRANSITION)
    sqrt_p_tr = ld(gp, L.GP_SQRT_P_TRANSITION)
    inv_p_tr = ld(gp, L.GP_INV_P_TRANSITION)
    cd = ld(gp, L.GP_CD)
    beta = ld(gp, L.GP_BULK_MODULUS)
    floor = ld(gp, L.GP_CAVITATION_P)
    cv_area = ld(gp, L.GP_CV_AREA)
    cv_cd = ld(gp, L.GP_CV_CD_MAX)
    theta = ld(x, L.S_THETA)
    omega = ld(x, L.S_OMEGA)

    # ---- surface (3.2.3): real kinematics, backlash, lug/spar/surface torques; loads close the loop
    thp1, inv_arm1, k1 = kinematics_at(d, 0, ld(x, L.S_XP))
    thp2, inv_arm2, k2 = kinematics_at(d, 1, ld(x, L.N_LANE_STATE + L.S_XP))
    b1 = backlash_output(thp1, ld(d, L.D_LANE0 + L.DL_BACKLASH_OUT), ld2(lp, 0, L.LP_BACKLASH_HALF))
    b2 = backlash_output(thp2, ld(d, L.D_LANE0 + L.N_LANE_DISC + L.DL_BACKLASH_OUT), ld2(lp, 1, L.LP_BACKLASH_HALF))
    theta_s, t1, t2, t_surf = surface_torques(theta, b1, b2, k1, k2, ld(gp, L.GP_SURF_STIFFNESS))
    st(dx, L.S_THETA, omega)
    st(dx, L.S_OMEGA, surface_acceleration(t_surf, omega, hinge_moment, ld(gp, L.GP_INV_SURF_INERTIA),
                                           ld(gp, L.GP_SURF_DAMPING)))
    st(aux, L.A_SPAR_ANGLE, theta_s)
    st(aux, L.A_RAM_ANGLE, thp1)
    st(aux, L.A_RAM_ANGLE + 1, thp2)

    for lane in range(2):
        o = lane * L.N_LANE_STATE
        j = L.D_LANE0 + lane * L.N_LANE_DISC
        load = t1 * inv_arm1 if lane == 0 else t2 * inv_arm2  # Fr = T / arm
        # ---- failures (4.3) and mode-select valve (2.3), failures.py
        current = ld(x, o + L.S_CURRENT)
        kf = ld2(lp, lane, L.LP_FEEDBACK_SPRING)
        if any_plant(ld(d, j + L.DL_FAIL_TYPE) != 0.0):
            current, kf = coil_current_and_feedback_spring(current, kf, t, d, j, ld(gp, L.GP_CURRENT_LIMIT))
        t_pass = ld(d, j + L.DL_PASSIVATED_AT)
        msv = splat(current, 0.0)
        passivated = (t_pass >= 0.0) & (t >= t_pass)
        if any_plant(passivated):
            current = select(passivated, 0.0, current)  # the servo coil is de-energised on the passivation command
            msv = mode_select_position(t, t_pass, ld(gp, L.GP_MSV_SWITCH_TIME))
        st(aux, L.A_LOAD + lane, load)
        ps_sup = ld(x, o + L.S_SUPPLY_P)
        ps = ld(x, o + L.S_INLET_P)
        pt = ld(x, o + L.S_RETURN_P)
        p1 = ld(x, o + L.S_P1)
        p2 = ld(x, o + L.S_P2)
        xp = ld(x, o + L.S_XP)
        vp = ld(x, o + L.S_VP)

        # ---- supply (3.1) and inlet check valve (eq 3.9-3.11)
        qs_cv = check_valve_flow_in3_s(cv_area, ps_sup, ps, ld(gp, L.GP_INLET_CRACK), cv_cd, ld(gp, L.GP_INLET_INV_RAMP), k_rho)
        st(dx, o + L.S_SUPPLY_P, supply_pressure_rate_psi_s(ld2(lp, lane, L.LP_SUPPLY_PRESSURE),
                                                            ld2(lp, lane, L.LP_SUPPLY_LOSS_GAIN), qs_cv, ps_sup,
                                                            ld(gp, L.GP_INV_FLUID_TAU)))
        # ---- EHSV second stage (eq 3.16-3.19)
        q1, q2, qs_ehsv, qt_ehsv = spool_flows(
            ld(x, o + L.S_SPOOL_X), ps, pt, p1, p2, ld(gp, L.GP_OVERLAP), ld(gp, L.GP_SLOT_LENGTH), ld(gp, L.GP_SLOT_WIDTH),
            ld(gp, L.GP_ALEAK1), ld(gp, L.GP_ALEAK1 + 1), ld(gp, L.GP_ALEAK1 + 2), ld(gp, L.GP_ALEAK1 + 3), ld(gp, L.GP_ALEAK5),
            cd, k_rho, p_tr, sqrt_p_tr, inv_p_tr, 1.0 - msv)
        dpi = line_pressure_rate_psi_s(ld(gp, L.GP_BETA_OVER_V_INLET), qs_cv - qs_ehsv)
        st(dx, o + L.S_INLET_P, select((ps <= floor) & (dpi < 0.0), 0.0, dpi))

        # ---- chambers (eq 3.20-3.25) with leakage and anti-cavitation valves
        q_int = orifice_flow_in3_s(cd, ld(gp, L.GP_AINT), p1 - p2, k_rho, p_tr, sqrt_p_tr, inv_p_tr)
        if any_plant(passivated):  # damped mode: the damping orifice joins the chambers (msv = 0 elsewhere)
            q_int = q_int + orifice_flow_in3_s(cd, msv * ld(gp, L.GP_DAMPING_ORIFICE), p1 - p2, k_rho, p_tr, sqrt_p_tr,
                                               inv_p_tr)
        q_ext1 = orifice_flow_in3_s(cd, ld(gp, L.GP_AEXT), p1, k_rho, p_tr, sqrt_p_tr, inv_p_tr)
        q_ext2 = orifice_flow_in3_s(cd, ld(gp, L.GP_AEXT), p2, k_rho, p_tr, sqrt_p_tr, inv_p_tr)
        q_ac1 = check_valve_flow_in3_s(cv_area, pt, p1, ld(gp, L.GP_ANTICAV_CRACK), cv_cd, ld(gp, L.GP_ANTICAV_INV_RAMP), k_rho)
        q_ac2 = check_valve_flow_in3_s(cv_area, pt, p2, ld(gp, L.GP_ANTICAV_CRACK), cv_cd, ld(gp, L.GP_ANTICAV_INV_RAMP), k_rho)
        area = ld2(lp, lane, L.LP_PISTON_AREA)
        v1, v2 = chamber_volumes_in3(ld2(lp, lane, L.LP_V01), ld2(lp, lane, L.LP_V02), area, xp)
        inv_v1, inv_v2 = inverse_chamber_volumes_per_in3(v1, v2)
        st(dx, o + L.S_P1, chamber_pressure_rate_psi_s(beta, inv_v1, q1 - area * vp - q_int - q_ext1 + q_ac1, p1, floor))
        st(dx, o + L.S_P2, chamber_pressure_rate_psi_s(beta, inv_v2, area * vp + q_int - q_ext2 - q2 + q_ac2, p2, floor))

        # ---- return line and return check valve (eq 3.12)
        qt_cv = check_valve_flow_in3_s(cv_area, pt, ld(gp, L.GP_SYSTEM_RETURN_P), ld(gp, L.GP_RETURN_CRACK), cv_cd,
                                       ld(gp, L.GP_RETURN_INV_RAMP), k_rho)
        dpt = line_pressure_rate_psi_s(ld(gp, L.GP_BETA_OVER_V_RETURN), qt_ehsv - qt_cv - q_ac1 - q_ac2)
        st(dx, o + L.S_RETURN_P, select((pt <= floor) & (dpt < 0.0), 0.0, dpt))
        st(aux, L.A_SUPPLY_FLOW + lane, qs_cv)
        st(aux, L.A_RETURN_FLOW + lane, qt_cv)
        st(aux, L.A_ANTICAV_FLOW + lane, q_ac1 + q_ac2)
        st(aux, L.A_EXT_LEAK_FLOW + lane, q_ext1 + q_ext2)

        # ---- piston (eq 3.26-3.27)
        fric = friction_force_lbf(vp, ld2(lp, lane, L.LP_FRICTION), ld(gp, L.GP_INV_FRICTION_VELOCITY))
        stop = end_stop_force_lbf(xp, vp, ld(gp, L.GP_XP_MAX), ld(gp, L.GP_XP_MIN), ld(gp, L.GP_STOP_STIFFNESS),
                                  ld(gp, L.GP_STOP_DAMPING))
        st(dx, o + L.S_XP, vp)
        st(dx, o + L.S_VP, piston_acceleration(p1, p2, vp, area, ld2(lp, lane, L.LP_INV_PISTON_MASS),
                                               ld2(lp, lane, L.LP_PISTON_DAMPING), fric, load, stop))

        # ---- EHSV first stage (eq 3.13-3.15)
        arm_angle = ld(x, o + L.S_ARM_ANGLE)
        spool_v = ld(x, o + L.S_SPOOL_V)
        st(aux, L.A_COIL_CURRENT + lane, current)
        st(dx, o + L.S_ARM_ANGLE, ld(x, o + L.S_ARM_RATE))
        st(dx, o + L.S_ARM_RATE, armature_acceleration(current, arm_angle, ld(x, o + L.S_SPOOL_X), ld(gp, L.GP_KT),
                                                       ld(gp, L.GP_INV_JA), ld(gp, L.GP_FLAPPER_R), ld(gp, L.GP_SPOOL_B), kf))
        st(dx, o + L.S_SPOOL_X, spool_v)
        st(dx, o + L.S_SPOOL_V, ld(x, o + L.S_SPOOL_A))
        st(dx, o + L.S_SPOOL_A, pilot_stage_jerk(arm_angle, spool_v, ld(x, o + L.S_SPOOL_A), ld(gp, L.GP_FLAPPER_R),
                                                 ld(gp, L.GP_KQP_AV), ld(gp, L.GP_WHP), ld(gp, L.GP_ZHP)))

        # ---- servo-amplifier (3.2.1.4) and LVDT (3.2.1.1) filters
        dac = ld(d, j + L.DL_DAC_CURRENT)
        st(dx, o + L.S_CURRENT, first_order_rate(ld2(lp, lane, L.LP_SERVO_AMP_GAIN) * dac, ld(x, o + L.S_CURRENT),
                                                 ld(gp, L.GP_SA_WC)))
        st(dx, o + L.S_LVDT, first_order_rate(xp, ld(x, o + L.S_LVDT), ld(gp, L.GP_LVDT_WC)))


# Inlined (numba IR) into the Euler sub-steps of advance_frames and _advance_block: a call per
# sub-step cost ~17 % of it. No cache of its own: it is compiled as part of its callers. Its
# arguments are memory views (simd.py), not arrays, so that the inlining adds no reference counting.
_derivatives_inlined = njit(error_model="numpy", inline="always")(_derivatives)


@njit(cache=True, error_model="numpy")
def derivatives(x, d, lp, gp, t, hinge_moment, dx, aux):
    """dx/dt of one plant (per-plant arrays: state, memory, lane and global parameters) at time t,
    into dx; fills aux. The Runge-Kutta stages and the tests call this; the Euler loops inline it."""
    _derivatives_inlined(plant_view(x), plant_view(d), plant_view(lp), plant_view(gp), t, hinge_moment,
                         plant_view(dx), plant_view(aux))


@njit(cache=True, error_model="numpy", inline="always")
def _after_step(x, d, lp, gp):
    """Travel stops of the EHSV (flapper against a nozzle, spool against its end caps; they only
    matter once the feedback spring is broken) and the commit of the backlash play operators.
    Generic (simd.py)."""
    th_stop = ld(gp, L.GP_FLAPPER_STOP)
    xv_stop = ld(gp, L.GP_SPOOL_STOP)
    for lane in range(2):
        o = lane * L.N_LANE_STATE
        arm = ld(x, o + L.S_ARM_ANGLE)
        hi = arm > th_stop
        lo = arm < -th_stop
        if any_plant(hi | lo):
            rate = ld(x, o + L.S_ARM_RATE)
            st(x, o + L.S_ARM_ANGLE, select(hi, th_stop, select(lo, -th_stop, arm)))
            st(x, o + L.S_ARM_RATE, select((hi & (rate > 0.0)) | (lo & (rate < 0.0)), 0.0, rate))
        xv = ld(x, o + L.S_SPOOL_X)
        hi = xv > xv_stop
        lo = xv < -xv_stop
        if any_plant(hi | lo):
            v = ld(x, o + L.S_SPOOL_V)
            st(x, o + L.S_SPOOL_X, select(hi, xv_stop, select(lo, -xv_stop, xv)))
            halt = (hi & (v > 0.0)) | (lo & (v < 0.0))
            st(x, o + L.S_SPOOL_V, select(halt, 0.0, v))
            st(x, o + L.S_SPOOL_A, select(halt, 0.0, ld(x, o + L.S_SPOOL_A)))
        th, _inv_arm, _k = kinematics_at(d, lane, ld(x, o + L.S_XP))
        j = L.D_LANE0 + lane * L.N_LANE_DISC + L.DL_BACKLASH_OUT
        st(d, j, backlash_output(th, ld(d, j), ld2(lp, lane, L.LP_BACKLASH_HALF)))


@njit(cache=True, error_model="numpy", inline="always")
def _euler_update(x, dx, dt, dt2):
    """Semi-implicit (symplectic) Euler, one derivative evaluation: the rates advance first and the
    positions integrate the new rates (piston, surface, armature, spool chain xv' = v, v' = a,
    a' = jerk), so the undamped armature mode (~760 Hz) stays neutrally stable; pressures and
    filters are forward Euler. Generic (simd.py): views of one plant or of a block."""
    for i in range(L.N_STATE):
        st(x, i, ld(x, i) + dt * ld(dx, i))
    for lane in range(2):
        o = lane * L.N_LANE_STATE
        st(x, o + L.S_XP, ld(x, o + L.S_XP) + dt2 * ld(dx, o + L.S_VP))
        st(x, o + L.S_ARM_ANGLE, ld(x, o + L.S_ARM_ANGLE) + dt2 * ld(dx, o + L.S_ARM_RATE))
        st(x, o + L.S_SPOOL_V, ld(x, o + L.S_SPOOL_V) + dt2 * ld(dx, o + L.S_SPOOL_A))
        st(x, o + L.S_SPOOL_X, ld(x, o + L.S_SPOOL_X) + dt2 * (ld(dx, o + L.S_SPOOL_V) + dt * ld(dx, o + L.S_SPOOL_A)))
    st(x, L.S_THETA, ld(x, L.S_THETA) + dt2 * ld(dx, L.S_OMEGA))


@njit(cache=True, error_model="numpy")
def substep_runge_kutta(x, d, lp, gp, t, hinge_moment, aux, work, order):
    """Heun (order 2) or classic RK4 (order 4): the references for the convergence checks (one plant)."""
    dt = ld(gp, L.GP_DT)
    n = x.shape[0]
    k1 = work[0]
    k2 = work[1]
    xs = work[2]
    derivatives(x, d, lp, gp, t, hinge_moment, k1, aux)
    if order == 2:
        for i in range(n):
            xs[i] = x[i] + dt * k1[i]
        derivatives(xs, d, lp, gp, t + dt, hinge_moment, k2, work[5])
        for i in range(n):
            x[i] += 0.5 * dt * (k1[i] + k2[i])
    else:
        k3 = work[3]
        k4 = work[4]
        for i in range(n):
            xs[i] = x[i] + 0.5 * dt * k1[i]
        derivatives(xs, d, lp, gp, t + 0.5 * dt, hinge_moment, k2, work[5])
        for i in range(n):
            xs[i] = x[i] + 0.5 * dt * k2[i]
        derivatives(xs, d, lp, gp, t + 0.5 * dt, hinge_moment, k3, work[5])
        for i in range(n):
            xs[i] = x[i] + dt * k3[i]
        derivatives(xs, d, lp, gp, t + dt, hinge_moment, k4, work[5])
        for i in range(n):
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True, error_model="numpy")
def computer_frame(x, d, lp, gp, theta_cmd_deg):
    """_computer_frame on per-plant arrays."""
    _computer_frame(plant_view(x), plant_view(d), plant_view(lp), plant_view(gp), theta_cmd_deg)


@njit(cache=True, error_model="numpy")
def _computer_frame(x, d, lp, gp, theta_cmd_deg):
    """The 500 Hz flight-control computer (3.2.1): ADC, command path, PID, DAC, for both lanes.

    An LVDT OMF corrupts the ADC sample (failures.py); a passivated lane's PID is frozen and its
    DAC current held at zero. One plant: plant or column views (simd.py)."""
    ts = ld(gp, L.GP_FRAME_PERIOD)
    t = ld(d, L.D_FRAME) * ts
    rl = rate_limit(theta_cmd_deg, ld(d, L.D_RATE_LIMITED_CMD), ld(gp, L.GP_RATE_LIMIT), ts)
    st(d, L.D_RATE_LIMITED_CMD, rl)
    cmd = clamp(rl, ld(gp, L.GP_CMD_MIN), ld(gp, L.GP_CMD_MAX))
    xp_cmd = ram_command_in(cmd, ld(gp, L.GP_L0_NOM), ld(gp, L.GP_C_NOM), ld(gp, L.GP_R_NOM), ld(gp, L.GP_THETA0_NOM))
    for lane in range(2):
        j = L.D_LANE0 + lane * L.N_LANE_DISC
        meas = ld2(lp, lane, L.LP_LVDT_GAIN) * ld(x, lane * L.N_LANE_STATE + L.S_LVDT) + ld2(lp, lane, L.LP_LVDT_BIAS)
        ftype = ld(d, j + L.DL_FAIL_TYPE)
        if ftype != 0.0:
            meas = lvdt_sample_with_failure(meas, t, ftype, ld(d, j + L.DL_FAIL_ONSET), ld(d, j + L.DL_FAIL_FREQ),
                                            ld(d, j + L.DL_FAIL_AMP), ld(d, j + L.DL_FAIL_WAVE),
                                            ld(d, j + L.DL_FAIL_PHASE))
        st(d, j + L.DL_LVDT_SAMPLE, meas)
        st(d, j + L.DL_XP_CMD, xp_cmd)
        t_pass = ld(d, j + L.DL_PASSIVATED_AT)
        if t_pass >= 0.0 and t >= t_pass:
            st(d, j + L.DL_DAC_CURRENT, 0.0)
            continue
        err = xp_cmd - meas
        u, integ = pid_step(err, ld(d, j + L.DL_PREV_ERROR), ld(d, j + L.DL_INTEGRAL), ld(gp, L.GP_KP), ld(gp, L.GP_KI),
                            ld(gp, L.GP_KD), ld(gp, L.GP_INT_LIMIT), ld(gp, L.GP_CURRENT_LIMIT), ts, ld(gp, L.GP_PID_FORM),
                            ld(gp, L.GP_PID_OUTPUT_GAIN))
        st(d, j + L.DL_INTEGRAL, integ)
        st(d, j + L.DL_PREV_ERROR, err)
        st(d, j + L.DL_DAC_CURRENT, u)


@njit(cache=True, error_model="numpy", inline="always")
def _start_frame(x, d, lp, gp, theta_cmd_deg):
    """What one plant does at the top of a 2 ms frame: the computer, then the refit of its real
    kinematics around the rams' positions (surface.refit_kinematics)."""
    _computer_frame(x, d, lp, gp, theta_cmd_deg)
    for lane in range(2):
        refit_kinematics(d, lp, lane, ld(x, lane * L.N_LANE_STATE + L.S_XP))


# ---------------------------------------------------------------- recorded signals
@njit(cache=True, error_model="numpy")
def record(x, d, lp, aux, t, row, switch_time_s):
    """One row of signals (layout.SIG_*) of one plant (plant or column views, simd.py) into the array row."""
    row[L.SIG_TIME] = t
    row[L.SIG_SURFACE_DEG] = -ld(x, L.S_THETA) * 180.0 / math.pi
    row[L.SIG_COMMAND_DEG] = ld(d, L.D_RATE_LIMITED_CMD)
    for lane in range(2):
        o = lane * L.N_LANE_STATE
        j = L.D_LANE0 + lane * L.N_LANE_DISC
        row[L.SIG_RAM + lane] = ld(x, o + L.S_XP)
        row[L.SIG_RAM_CMD + lane] = ld(d, j + L.DL_XP_CMD)
        row[L.SIG_LVDT + lane] = ld(d, j + L.DL_LVDT_SAMPLE)
        row[L.SIG_P1 + lane] = ld(x, o + L.S_P1)
        row[L.SIG_P2 + lane] = ld(x, o + L.S_P2)
        row[L.SIG_SPOOL + lane] = ld(x, o + L.S_SPOOL_X)
        row[L.SIG_CURRENT + lane] = ld(x, o + L.S_CURRENT)
        row[L.SIG_DAC + lane] = ld(d, j + L.DL_DAC_CURRENT)
        row[L.SIG_LOAD + lane] = ld(aux, L.A_LOAD + lane)
        row[L.SIG_SUPPLY_FLOW + lane] = ld(aux, L.A_SUPPLY_FLOW + lane)
        row[L.SIG_INLET_P + lane] = ld(x, o + L.S_INLET_P)
        row[L.SIG_RETURN_P + lane] = ld(x, o + L.S_RETURN_P)
        row[L.SIG_SUPPLY_P + lane] = ld(x, o + L.S_SUPPLY_P)
        row[L.SIG_COIL_CURRENT + lane] = ld(aux, L.A_COIL_CURRENT + lane)
        row[L.SIG_LVDT_SENSOR + lane] = ld2(lp, lane, L.LP_LVDT_GAIN) * ld(x, o + L.S_LVDT) + ld2(lp, lane, L.LP_LVDT_BIAS)
        row[L.SIG_MODE + lane] = mode_select_position(t, ld(d, j + L.DL_PASSIVATED_AT), switch_time_s)
    row[L.SIG_FORCE_FIGHT] = ld(aux, L.A_LOAD) - ld(aux, L.A_LOAD + 1)
    row[L.SIG_SPAR_DEG] = -ld(aux, L.A_SPAR_ANGLE) * 180.0 / math.pi


@njit(cache=True, error_model="numpy")
def first_invalid(x, gp):
    """Index of the first state that is non-finite or outside its physical range (pressures within
    [GP_VALID_P_MIN, GP_VALID_P_MAX], rams within the stroke +-0.25 in, surface within +-90 deg);
    -1 when the state is valid. A fixed-step explicit integration that goes unstable lands here.
    One plant (a plant or column view, simd.py)."""
    for i in range(L.N_STATE):
        if not math.isfinite(ld(x, i)):
            return i
    for lane in range(2):
        o = lane * L.N_LANE_STATE
        for s in (L.S_SUPPLY_P, L.S_INLET_P, L.S_RETURN_P, L.S_P1, L.S_P2):
            if ld(x, o + s) < ld(gp, L.GP_VALID_P_MIN) or ld(x, o + s) > ld(gp, L.GP_VALID_P_MAX):
                return o + s
        if ld(x, o + L.S_XP) > ld(gp, L.GP_XP_MAX) + 0.25 or ld(x, o + L.S_XP) < ld(gp, L.GP_XP_MIN) - 0.25:
            return o + L.S_XP
    if abs(ld(x, L.S_THETA)) > 0.5 * math.pi:
        return L.S_THETA
    return -1


@njit(cache=True, error_model="numpy")
def advance_frames(x, d, lp, gp, fat, fat_model, theta_cmd_deg, hinge_moment_inlbf, dx, aux, work, out,
                   decimation, out_start):
    """Run ``len(theta_cmd_deg)`` computer frames of one plant; command and hinge moment are given
    per frame.

    ``fat`` (N_FATIGUE, k) rainflow states and ``fat_model`` (N_FATIGUE, MODEL_SIZE) damage models
    of the four rupture points (fatigue.py; rows FAT_ROD/FAT_LUG per lane, layout.py): the reaction
    loads are fed to them every gp[GP_FATIGUE_DECIMATION] sub-steps; pass (0, k) arrays to skip.
    Records one row of signals every ``decimation`` sub-steps into ``out`` from row ``out_start``
    (pass an empty (0, layout.N_SIG) array to record nothing). Returns (status, rows_written): status is -1
    when all went well, else the index of the first invalid state (first_invalid; the frame is in
    d[D_FRAME]).
    """
    xv, dv, lpv, gpv, dxv, auxv = (plant_view(x), plant_view(d), plant_view(lp), plant_view(gp), plant_view(dx),
                                   plant_view(aux))
    nsub = int(ld(gp, L.GP_SUBSTEPS))
    dt = ld(gp, L.GP_DT)
    dt2 = dt * dt
    method = ld(gp, L.GP_INTEGRATOR)  # 0: symplectic Euler, 1: Heun, 2: RK4
    euler = method == 0.0
    n_frames = theta_cmd_deg.shape[0]
    row = out_start
    n_rows = out.shape[0]
    fat_every = int(ld(gp, L.GP_FATIGUE_DECIMATION))
    track_fatigue = fat.shape[0] == L.N_FATIGUE
    # the frame's load samples (lane, sample), fed to the counters once per frame (one call per row)
    loads = np.empty((2, nsub // fat_every + 1))
    for k in range(n_frames):
        _start_frame(xv, dv, lpv, gpv, theta_cmd_deg[k])
        n_loads = 0
        frame = d[L.D_FRAME]
        hm = hinge_moment_inlbf[k]
        base = frame * nsub
        fat_phase = (int(frame) * nsub) % fat_every  # sub-steps since the last fatigue sample, mod fat_every
        for j in range(nsub):
            t = (base + j) * dt  # the same float as the batch's (advance_batch)
            rec = decimation > 0 and row < n_rows and (int(frame) * nsub + j) % decimation == 0
            if euler:
                _derivatives_inlined(xv, dv, lpv, gpv, t, hm, dxv, auxv)
                if rec:  # the state at the start of this sub-step, with the aux of its derivative
                    record(xv, dv, lpv, auxv, t, out[row], ld(gp, L.GP_MSV_SWITCH_TIME))
                    row += 1
                _euler_update(xv, dxv, dt, dt2)
            else:
                if rec:
                    derivatives(x, d, lp, gp, t, hm, dx, aux)
                    record(xv, dv, lpv, auxv, t, out[row], ld(gp, L.GP_MSV_SWITCH_TIME))
                    row += 1
                substep_runge_kutta(x, d, lp, gp, t, hm, aux, work, 2 if method == 1.0 else 4)
            _after_step(xv, dv, lpv, gpv)
            if fat_phase == 0:
                # reaction loads Fr1, Fr2 at the start of the sub-step (aux of its derivative call)
                loads[0, n_loads] = aux[L.A_LOAD]
                loads[1, n_loads] = aux[L.A_LOAD + 1]
                n_loads += 1
            fat_phase += 1
            if fat_phase == fat_every:
                fat_phase = 0
        if track_fatigue:
            for r in range(L.N_FATIGUE):
                rainflow_push_array(fat[r], loads[r // 2, :n_loads], fat_model[r])
        d[L.D_FRAME] = frame + 1.0
        bad = first_invalid(xv, gpv)
        if bad >= 0:
            return bad, row - out_start
    return -1, row - out_start


def new_work():
    """Scratch arrays of advance_frames: (dx, aux, work)."""
    return np.zeros(L.N_STATE), np.zeros(L.N_AUX), np.zeros((6, L.N_STATE))


NO_FATIGUE = (np.zeros((0, 1)), np.zeros((0, 1)))  # pass as (fat, fat_model) to skip the counters


@njit(cache=True, error_model="numpy", inline="always")
def block_workspace_rows(gp):
    """Rows of _advance_block's (rows, 8) workspace: state, memory, lane parameters, dx, aux and
    the frame's load samples."""
    nsub = int(gp[L.GP_SUBSTEPS])
    cap = nsub // int(gp[L.GP_FATIGUE_DECIMATION]) + 1
    return 2 * L.N_STATE + L.N_DISC + 2 * L.N_LANE_PARAM + L.N_AUX + 2 * cap


@njit(cache=True, error_model="numpy")
def _advance_block(b, x, d, lp, gp, fat, fat_model, cmd, hm, out, status, ws):
    """advance_frames (symplectic Euler) for plants 8b .. 8b+7 of a batch at once, one plant per
    SIMD slot (simd.py): the same generic statements as the single plant's, on F64x8 vectors. The
    plants are copied into block views of the caller's workspace ``ws`` (block_workspace_rows x 8)
    and back; a short last block repeats its last plant in the spare slots and discards them.
    Records one row per frame (at its first sub-step) when ``out`` has rows."""
    n = x.shape[0]
    i0 = b * WIDTH
    count = min(WIDTH, n - i0)
    nsub = int(ld(gp, L.GP_SUBSTEPS))
    fat_every = int(ld(gp, L.GP_FATIGUE_DECIMATION))
    cap = nsub // fat_every + 1
    r_d = L.N_STATE
    r_lp = r_d + L.N_DISC
    r_dx = r_lp + 2 * L.N_LANE_PARAM
    r_aux = r_dx + L.N_STATE
    r_loads = r_aux + L.N_AUX
    xv = block_rows_view(ws, 0, 0)
    dv = block_rows_view(ws, r_d, 0)
    lpv = block_rows_view(ws, r_lp, L.N_LANE_PARAM)
    dxv = block_rows_view(ws, r_dx, 0)
    auxv = block_rows_view(ws, r_aux, 0)
    loadv = block_rows_view(ws, r_loads, 0)
    gpv = plant_view(gp)
    plant = np.empty(WIDTH, dtype=np.int64)
    alive = np.zeros(WIDTH, dtype=np.bool_)
    phase = np.zeros(WIDTH, dtype=np.int64)
    n_loads = np.zeros(WIDTH, dtype=np.int64)
    for q in range(WIDTH):
        i = i0 + min(q, count - 1)
        plant[q] = i
        alive[q] = q < count
        _copy_into_block(x[i], d[i], lp[i], ws, q, r_d, r_lp)
    dt = ld(gp, L.GP_DT)
    dt2 = dt * dt
    n_frames = cmd.shape[1]
    n_rows = out.shape[1]
    track_fatigue = fat.shape[1] == L.N_FATIGUE
    switch_time = ld(gp, L.GP_MSV_SWITCH_TIME)
    same_phase = nsub % fat_every == 0  # every frame starts on a sample: all plants sample together
    for k in range(n_frames):
        hmv = splat(ld(dv, L.D_FRAME), 0.0)  # a vector, filled plant by plant below
        for q in range(WIDTH):
            _start_frame(view_column(xv, q), view_column(dv, q), view_column(lpv, q), gpv, cmd[plant[q], k])
            hmv = with_plant_value(hmv, q, hm[plant[q], k])
            phase[q] = (int(ws[r_d + L.D_FRAME, q]) * nsub) % fat_every
        frame = ld(dv, L.D_FRAME)
        base = frame * nsub
        for j in range(nsub):
            t = (base + j) * dt
            _derivatives_inlined(xv, dv, lpv, gpv, t, hmv, dxv, auxv)
            if j == 0 and k < n_rows:
                for q in range(WIDTH):
                    if alive[q]:
                        record(view_column(xv, q), view_column(dv, q), view_column(lpv, q), view_column(auxv, q),
                               plant_value(t, q), out[plant[q], k], switch_time)
            _euler_update(xv, dxv, dt, dt2)
            _after_step(xv, dv, lpv, gpv)
            if track_fatigue and same_phase:
                if j % fat_every == 0:
                    m = n_loads[0]
                    st(loadv, m, ld(auxv, L.A_LOAD))
                    st(loadv, cap + m, ld(auxv, L.A_LOAD + 1))
                    n_loads[:] = m + 1
            elif track_fatigue:
                for q in range(WIDTH):
                    if phase[q] == 0:
                        m = n_loads[q]
                        ws[r_loads + m, q] = ws[r_aux + L.A_LOAD, q]
                        ws[r_loads + cap + m, q] = ws[r_aux + L.A_LOAD + 1, q]
                        n_loads[q] = m + 1
                    phase[q] += 1
                    if phase[q] == fat_every:
                        phase[q] = 0
        if track_fatigue:
            for q in range(WIDTH):
                if alive[q]:
                    for r in range(L.N_FATIGUE):
                        o = r_loads + (r // 2) * cap
                        rainflow_push_array(fat[plant[q], r], ws[o:o + n_loads[q], q], fat_model[r])
            n_loads[:] = 0
        st(dv, L.D_FRAME, frame + 1.0)
        for q in range(WIDTH):
            if alive[q]:
                bad = first_invalid(view_column(xv, q), gpv)
                if bad >= 0:  # stop this plant here, as advance_frames does
                    status[plant[q]] = bad
                    alive[q] = False
                    x[plant[q]] = ws[:L.N_STATE, q]
                    d[plant[q]] = ws[r_d:r_d + L.N_DISC, q]
    for q in range(count):
        if alive[q]:
            status[plant[q]] = -1
            x[plant[q]] = ws[:L.N_STATE, q]
            d[plant[q]] = ws[r_d:r_d + L.N_DISC, q]


@njit(cache=True, error_model="numpy", inline="always")
def _copy_into_block(x, d, lp, ws, q, r_d, r_lp):
    """Plant memory into column q of a block workspace (layout of _advance_block)."""
    for s in range(L.N_STATE):
        ws[s, q] = x[s]
    for s in range(L.N_DISC):
        ws[r_d + s, q] = d[s]
    for lane in range(2):
        for s in range(L.N_LANE_PARAM):
            ws[r_lp + lane * L.N_LANE_PARAM + s, q] = lp[lane, s]


@njit(cache=True, error_model="numpy", inline="always")
def _block_workspaces(n_plants, gp):
    """One (block_workspace_rows, 8) workspace per block of 8 plants, zeroed (once per call)."""
    return np.zeros(((n_plants + WIDTH - 1) // WIDTH, block_workspace_rows(gp), WIDTH))


@njit(cache=True, error_model="numpy")
def _advance_plant(i, x, d, lp, gp, fat, fat_model, cmd, hm, dx, aux, work, out, decimation, status):
    """Plant i of a batch on its own (advance_frames); its status into status[i]."""
    s, _rows = advance_frames(x[i], d[i], lp[i], gp, fat[i], fat_model, cmd[i], hm[i], dx[i], aux[i], work[i], out[i],
                              decimation, 0)
    status[i] = s


@njit(cache=True, error_model="numpy", inline="always")
def _blockable(gp, out, decimation):
    """The block kernel covers the default set-up: symplectic Euler, one recorded row per frame."""
    return ld(gp, L.GP_INTEGRATOR) == 0.0 and (out.shape[1] == 0 or decimation == int(ld(gp, L.GP_SUBSTEPS)))


@njit(cache=True, error_model="numpy", parallel=True)
def advance_batch(x, d, lp, gp, fat, fat_model, cmd, hm, dx, aux, work, out, decimation, status):
    """advance_frames for a batch of plants (leading axis), in parallel across the cores (prange)
    and eight plants per SIMD block (_advance_block); status[i] as advance_frames returns it. Env i
    of a batch gives the same bits as the same plant alone (tests/test_env.py). Other integrators
    or recording rates run plant by plant (advance_frames)."""
    if _blockable(gp, out, decimation):
        ws = _block_workspaces(x.shape[0], gp)
        for b in prange(ws.shape[0]):
            _advance_block(b, x, d, lp, gp, fat, fat_model, cmd, hm, out, status, ws[b])
    else:
        for i in prange(x.shape[0]):
            _advance_plant(i, x, d, lp, gp, fat, fat_model, cmd, hm, dx, aux, work, out, decimation, status)


@njit(cache=True, error_model="numpy")
def advance_batch_serial(x, d, lp, gp, fat, fat_model, cmd, hm, dx, aux, work, out, decimation, status):
    """advance_batch on one core (a batch of one, or a subset): SIMD blocks where advance_batch
    uses them, so that both give the same bits. A separate function, not a second compile of the
    same one: numba's cache would give both the same entry."""
    if _blockable(gp, out, decimation) and x.shape[0] > 1:
        ws = _block_workspaces(x.shape[0], gp)
        for b in range(ws.shape[0]):
            _advance_block(b, x, d, lp, gp, fat, fat_model, cmd, hm, out, status, ws[b])
    else:
        for i in range(x.shape[0]):
            _advance_plant(i, x, d, lp, gp, fat, fat_model, cmd, hm, dx, aux, work, out, decimation, status)
