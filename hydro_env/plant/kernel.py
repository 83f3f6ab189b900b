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
                       friction_force_lbf, piston_acceleration)
from .ehsv import armature_acceleration, pilot_stage_jerk, spool_flows
from .electronics import clamp, first_order_rate, pid_step, ram_command_in, rate_limit
from .failures import (SPRING_RUPTURE, lvdt_sample_with_failure, mode_select_position,
                       servo_current_with_failure)
from ..fatigue import rainflow_push
from .orifice import orifice_flow_in3_s
from .supply import supply_pressure_rate_psi_s
from .surface import backlash_output, kinematics_lookup, surface_acceleration, surface_torques
from .valves import check_valve_flow_in3_s, line_pressure_rate_psi_s


def _derivatives(x, d, lp, gp, kin, t, hinge_moment, dx, aux):
    """dx/dt of the whole two-lane plant at time t; also fills ``aux`` (loads, flows, angles)."""
    k_rho = gp[L.GP_SQRT_2_RHO]
    p_tr = gp[L.GP_P_TRANSITION]
    cd = gp[L.GP_CD]
    beta = gp[L.GP_BULK_MODULUS]
    floor = gp[L.GP_CAVITATION_P]
    cv_area = gp[L.GP_CV_AREA]
    cv_cd = gp[L.GP_CV_CD_MAX]
    theta = x[L.S_THETA]
    omega = x[L.S_OMEGA]

    # ---- surface (3.2.3): real kinematics, backlash, lug/spar/surface torques; loads close the loop
    thp1, inv_arm1, k1 = kinematics_lookup(kin, 0, x[L.S_XP], gp[L.GP_KIN_X0], gp[L.GP_KIN_INV_H])
    thp2, inv_arm2, k2 = kinematics_lookup(kin, 1, x[L.N_LANE_STATE + L.S_XP], gp[L.GP_KIN_X0], gp[L.GP_KIN_INV_H])
    b1 = backlash_output(thp1, d[L.D_LANE0 + L.DL_BACKLASH_OUT], lp[0, L.LP_BACKLASH_HALF])
    b2 = backlash_output(thp2, d[L.D_LANE0 + L.N_LANE_DISC + L.DL_BACKLASH_OUT], lp[1, L.LP_BACKLASH_HALF])
    theta_s, t1, t2, t_surf = surface_torques(theta, b1, b2, k1, k2, gp[L.GP_SURF_STIFFNESS])
    dx[L.S_THETA] = omega
    dx[L.S_OMEGA] = surface_acceleration(t_surf, omega, hinge_moment, gp[L.GP_INV_SURF_INERTIA],
                                         gp[L.GP_SURF_DAMPING])
    aux[L.A_SPAR_ANGLE] = theta_s
    aux[L.A_RAM_ANGLE] = thp1
    aux[L.A_RAM_ANGLE + 1] = thp2

    for lane in range(2):
        o = lane * L.N_LANE_STATE
        j = L.D_LANE0 + lane * L.N_LANE_DISC
        load = t1 * inv_arm1 if lane == 0 else t2 * inv_arm2  # Fr = T / arm
        # ---- failures (4.3) and mode-select valve (2.3), failures.py
        current = x[o + L.S_CURRENT]
        kf = lp[lane, L.LP_FEEDBACK_SPRING]
        ftype = d[j + L.DL_FAIL_TYPE]
        if ftype != 0.0:
            current = servo_current_with_failure(current, t, ftype, d[j + L.DL_FAIL_ONSET], d[j + L.DL_FAIL_FREQ],
                                                 d[j + L.DL_FAIL_AMP], d[j + L.DL_FAIL_WAVE],
                                                 d[j + L.DL_FAIL_PHASE], gp[L.GP_CURRENT_LIMIT])
            if ftype == SPRING_RUPTURE and t >= d[j + L.DL_FAIL_ONSET]:
                kf = 0.0
        t_pass = d[j + L.DL_PASSIVATED_AT]
        msv = 0.0
        if t_pass >= 0.0 and t >= t_pass:
            current = 0.0  # the servo coil is de-energised on the passivation command
            msv = mode_select_position(t, t_pass, gp[L.GP_MSV_SWITCH_TIME])
        aux[L.A_LOAD + lane] = load
        ps_sup = x[o + L.S_SUPPLY_P]
        ps = x[o + L.S_INLET_P]
        pt = x[o + L.S_RETURN_P]
        p1 = x[o + L.S_P1]
        p2 = x[o + L.S_P2]
        xp = x[o + L.S_XP]
        vp = x[o + L.S_VP]

        # ---- supply (3.1) and inlet check valve (eq 3.9-3.11)
        qs_cv = check_valve_flow_in3_s(cv_area, ps_sup, ps, gp[L.GP_INLET_CRACK], cv_cd, gp[L.GP_INLET_INV_RAMP], k_rho)
        dx[o + L.S_SUPPLY_P] = supply_pressure_rate_psi_s(lp[lane, L.LP_SUPPLY_PRESSURE],
                                                          lp[lane, L.LP_SUPPLY_LOSS_GAIN], qs_cv, ps_sup,
                                                          gp[L.GP_INV_FLUID_TAU])
        # ---- EHSV second stage (eq 3.16-3.19)
        q1, q2, qs_ehsv, qt_ehsv = spool_flows(
            x[o + L.S_SPOOL_X], ps, pt, p1, p2, gp[L.GP_OVERLAP], gp[L.GP_SLOT_LENGTH], gp[L.GP_SLOT_WIDTH],
            gp[L.GP_ALEAK1], gp[L.GP_ALEAK1 + 1], gp[L.GP_ALEAK1 + 2], gp[L.GP_ALEAK1 + 3], gp[L.GP_ALEAK5],
            cd, k_rho, p_tr, 1.0 - msv)
        dpi = line_pressure_rate_psi_s(gp[L.GP_BETA_OVER_V_INLET], qs_cv - qs_ehsv)
        if ps <= floor and dpi < 0.0:
            dpi = 0.0
        dx[o + L.S_INLET_P] = dpi

        # ---- chambers (eq 3.20-3.25) with leakage and anti-cavitation valves
        q_int = orifice_flow_in3_s(cd, gp[L.GP_AINT], p1 - p2, k_rho, p_tr)
        if msv > 0.0:  # damped mode: the damping orifice joins the chambers
            q_int += orifice_flow_in3_s(cd, msv * gp[L.GP_DAMPING_ORIFICE], p1 - p2, k_rho, p_tr)
        q_ext1 = orifice_flow_in3_s(cd, gp[L.GP_AEXT], p1, k_rho, p_tr)
        q_ext2 = orifice_flow_in3_s(cd, gp[L.GP_AEXT], p2, k_rho, p_tr)
        q_ac1 = check_valve_flow_in3_s(cv_area, pt, p1, gp[L.GP_ANTICAV_CRACK], cv_cd, gp[L.GP_ANTICAV_INV_RAMP], k_rho)
        q_ac2 = check_valve_flow_in3_s(cv_area, pt, p2, gp[L.GP_ANTICAV_CRACK], cv_cd, gp[L.GP_ANTICAV_INV_RAMP], k_rho)
        area = lp[lane, L.LP_PISTON_AREA]
        v1, v2 = chamber_volumes_in3(lp[lane, L.LP_V01], lp[lane, L.LP_V02], area, xp)
        dx[o + L.S_P1] = chamber_pressure_rate_psi_s(beta, v1, q1 - area * vp - q_int - q_ext1 + q_ac1, p1, floor)
        dx[o + L.S_P2] = chamber_pressure_rate_psi_s(beta, v2, area * vp + q_int - q_ext2 - q2 + q_ac2, p2, floor)

        # ---- return line and return check valve (eq 3.12)
        qt_cv = check_valve_flow_in3_s(cv_area, pt, gp[L.GP_SYSTEM_RETURN_P], gp[L.GP_RETURN_CRACK], cv_cd,
                                       gp[L.GP_RETURN_INV_RAMP], k_rho)
        dpt = line_pressure_rate_psi_s(gp[L.GP_BETA_OVER_V_RETURN], qt_ehsv - qt_cv - q_ac1 - q_ac2)
        if pt <= floor and dpt < 0.0:
            dpt = 0.0
        dx[o + L.S_RETURN_P] = dpt
        aux[L.A_SUPPLY_FLOW + lane] = qs_cv
        aux[L.A_RETURN_FLOW + lane] = qt_cv
        aux[L.A_ANTICAV_FLOW + lane] = q_ac1 + q_ac2
        aux[L.A_EXT_LEAK_FLOW + lane] = q_ext1 + q_ext2

        # ---- piston (eq 3.26-3.27)
        fric = friction_force_lbf(vp, lp[lane, L.LP_FRICTION], gp[L.GP_FRICTION_VELOCITY])
        stop = end_stop_force_lbf(xp, vp, gp[L.GP_XP_MAX], gp[L.GP_XP_MIN], gp[L.GP_STOP_STIFFNESS],
                                  gp[L.GP_STOP_DAMPING])
        dx[o + L.S_XP] = vp
        dx[o + L.S_VP] = piston_acceleration(p1, p2, vp, area, lp[lane, L.LP_INV_PISTON_MASS],
                                             lp[lane, L.LP_PISTON_DAMPING], fric, load, stop)

        # ---- EHSV first stage (eq 3.13-3.15)
        aux[L.A_COIL_CURRENT + lane] = current
        dx[o + L.S_ARM_ANGLE] = x[o + L.S_ARM_RATE]
        dx[o + L.S_ARM_RATE] = armature_acceleration(current, x[o + L.S_ARM_ANGLE], x[o + L.S_SPOOL_X], gp[L.GP_KT],
                                                     gp[L.GP_INV_JA], gp[L.GP_FLAPPER_R], gp[L.GP_SPOOL_B], kf)
        dx[o + L.S_SPOOL_X] = x[o + L.S_SPOOL_V]
        dx[o + L.S_SPOOL_V] = x[o + L.S_SPOOL_A]
        dx[o + L.S_SPOOL_A] = pilot_stage_jerk(x[o + L.S_ARM_ANGLE], x[o + L.S_SPOOL_V], x[o + L.S_SPOOL_A],
                                               gp[L.GP_FLAPPER_R], gp[L.GP_KQP_AV], gp[L.GP_WHP], gp[L.GP_ZHP])

        # ---- servo-amplifier (3.2.1.4) and LVDT (3.2.1.1) filters
        dac = d[j + L.DL_DAC_CURRENT]
        dx[o + L.S_CURRENT] = first_order_rate(lp[lane, L.LP_SERVO_AMP_GAIN] * dac, x[o + L.S_CURRENT], gp[L.GP_SA_WC])
        dx[o + L.S_LVDT] = first_order_rate(xp, x[o + L.S_LVDT], gp[L.GP_LVDT_WC])


derivatives = njit(cache=True, error_model="numpy")(_derivatives)
# The same body inlined (numba IR) into the Euler sub-step only: the per-sub-step call into a
# separate function cost ~17 % of the sub-step (A/B in one process, same bits). Inlining it into
# every caller (RK stages, recording) multiplied the cold compile time by ~10. No cache of its own:
# it is compiled only as part of advance_frames.
_derivatives_inlined = njit(error_model="numpy", inline="always")(_derivatives)


@njit(cache=True, error_model="numpy", inline="always")
def _after_step(x, d, lp, gp, kin):
    """Travel stops of the EHSV (flapper against a nozzle, spool against its end caps; they only
    matter once the feedback spring is broken) and the commit of the backlash play operators."""
    th_stop = gp[L.GP_FLAPPER_STOP]
    xv_stop = gp[L.GP_SPOOL_STOP]
    for lane in range(2):
        o = lane * L.N_LANE_STATE
        if x[o + L.S_ARM_ANGLE] > th_stop:
            x[o + L.S_ARM_ANGLE] = th_stop
            if x[o + L.S_ARM_RATE] > 0.0:
                x[o + L.S_ARM_RATE] = 0.0
        elif x[o + L.S_ARM_ANGLE] < -th_stop:
            x[o + L.S_ARM_ANGLE] = -th_stop
            if x[o + L.S_ARM_RATE] < 0.0:
                x[o + L.S_ARM_RATE] = 0.0
        if x[o + L.S_SPOOL_X] > xv_stop:
            x[o + L.S_SPOOL_X] = xv_stop
            if x[o + L.S_SPOOL_V] > 0.0:
                x[o + L.S_SPOOL_V] = 0.0
                x[o + L.S_SPOOL_A] = 0.0
        elif x[o + L.S_SPOOL_X] < -xv_stop:
            x[o + L.S_SPOOL_X] = -xv_stop
            if x[o + L.S_SPOOL_V] < 0.0:
                x[o + L.S_SPOOL_V] = 0.0
                x[o + L.S_SPOOL_A] = 0.0
        th, _inv_arm, _k = kinematics_lookup(kin, lane, x[o + L.S_XP], gp[L.GP_KIN_X0], gp[L.GP_KIN_INV_H])
        j = L.D_LANE0 + lane * L.N_LANE_DISC + L.DL_BACKLASH_OUT
        d[j] = backlash_output(th, d[j], lp[lane, L.LP_BACKLASH_HALF])


@njit(cache=True, error_model="numpy")
def substep_runge_kutta(x, d, lp, gp, kin, t, hinge_moment, aux, work, order):
    """Heun (order 2) or classic RK4 (order 4): the references for the convergence checks."""
    dt = gp[L.GP_DT]
    n = x.shape[0]
    k1 = work[0]
    k2 = work[1]
    xs = work[2]
    derivatives(x, d, lp, gp, kin, t, hinge_moment, k1, aux)
    if order == 2:
        for i in range(n):
            xs[i] = x[i] + dt * k1[i]
        derivatives(xs, d, lp, gp, kin, t + dt, hinge_moment, k2, work[5])
        for i in range(n):
            x[i] += 0.5 * dt * (k1[i] + k2[i])
    else:
        k3 = work[3]
        k4 = work[4]
        for i in range(n):
            xs[i] = x[i] + 0.5 * dt * k1[i]
        derivatives(xs, d, lp, gp, kin, t + 0.5 * dt, hinge_moment, k2, work[5])
        for i in range(n):
            xs[i] = x[i] + 0.5 * dt * k2[i]
        derivatives(xs, d, lp, gp, kin, t + 0.5 * dt, hinge_moment, k3, work[5])
        for i in range(n):
            xs[i] = x[i] + dt * k3[i]
        derivatives(xs, d, lp, gp, kin, t + dt, hinge_moment, k4, work[5])
        for i in range(n):
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True, error_model="numpy")
def computer_frame(x, d, lp, gp, theta_cmd_deg):
    """The 500 Hz flight-control computer (3.2.1): ADC, command path, PID, DAC, for both lanes.

    An LVDT OMF corrupts the ADC sample (failures.py); a passivated lane's PID is frozen and its
    DAC current held at zero."""
    ts = gp[L.GP_FRAME_PERIOD]
    t = d[L.D_FRAME] * ts
    rl = rate_limit(theta_cmd_deg, d[L.D_RATE_LIMITED_CMD], gp[L.GP_RATE_LIMIT], ts)
    d[L.D_RATE_LIMITED_CMD] = rl
    cmd = clamp(rl, gp[L.GP_CMD_MIN], gp[L.GP_CMD_MAX])
    xp_cmd = ram_command_in(cmd, gp[L.GP_L0_NOM], gp[L.GP_C_NOM], gp[L.GP_R_NOM], gp[L.GP_THETA0_NOM])
    for lane in range(2):
        j = L.D_LANE0 + lane * L.N_LANE_DISC
        meas = lp[lane, L.LP_LVDT_GAIN] * x[lane * L.N_LANE_STATE + L.S_LVDT] + lp[lane, L.LP_LVDT_BIAS]
        ftype = d[j + L.DL_FAIL_TYPE]
        if ftype != 0.0:
            meas = lvdt_sample_with_failure(meas, t, ftype, d[j + L.DL_FAIL_ONSET], d[j + L.DL_FAIL_FREQ],
                                            d[j + L.DL_FAIL_AMP], d[j + L.DL_FAIL_WAVE], d[j + L.DL_FAIL_PHASE])
        d[j + L.DL_LVDT_SAMPLE] = meas
        d[j + L.DL_XP_CMD] = xp_cmd
        t_pass = d[j + L.DL_PASSIVATED_AT]
        if t_pass >= 0.0 and t >= t_pass:
            d[j + L.DL_DAC_CURRENT] = 0.0
            continue
        err = xp_cmd - meas
        u, integ = pid_step(err, d[j + L.DL_PREV_ERROR], d[j + L.DL_INTEGRAL], gp[L.GP_KP], gp[L.GP_KI],
                            gp[L.GP_KD], gp[L.GP_INT_LIMIT], gp[L.GP_CURRENT_LIMIT], ts, gp[L.GP_PID_FORM],
                            gp[L.GP_PID_OUTPUT_GAIN])
        d[j + L.DL_INTEGRAL] = integ
        d[j + L.DL_PREV_ERROR] = err
        d[j + L.DL_DAC_CURRENT] = u


# ---------------------------------------------------------------- recorded signals
SIG_TIME = 0
SIG_SURFACE_DEG = 1  # aircraft convention (+ = trailing edge down), deg
SIG_COMMAND_DEG = 2  # rate-limited, clamped command, deg
SIG_RAM = 3  # per lane
SIG_RAM_CMD = 5  # per lane (same for both lanes in the healthy computer)
SIG_LVDT = 7  # per lane, ADC sample
SIG_P1 = 9
SIG_P2 = 11
SIG_SPOOL = 13
SIG_CURRENT = 15  # servo current into the EHSV, mA
SIG_DAC = 17  # PID current command held by the DAC, mA
SIG_LOAD = 19  # reaction load Fr, lbf
SIG_FORCE_FIGHT = 21
SIG_SUPPLY_FLOW = 22
SIG_INLET_P = 24
SIG_RETURN_P = 26
SIG_SUPPLY_P = 28
SIG_SPAR_DEG = 30
SIG_COIL_CURRENT = 31  # per lane: current in the EHSV coil after failures / passivation, mA
SIG_MODE = 33  # per lane: mode-select valve position, 0 active .. 1 damped
SIG_LVDT_SENSOR = 35  # per lane: what a healthy LVDT reads now (Tol * filtered position + bias), in
N_SIG = 37


@njit(cache=True, error_model="numpy")
def record(x, d, lp, aux, t, row, switch_time_s):
    row[SIG_TIME] = t
    row[SIG_SURFACE_DEG] = -x[L.S_THETA] * 180.0 / math.pi
    row[SIG_COMMAND_DEG] = d[L.D_RATE_LIMITED_CMD]
    for lane in range(2):
        o = lane * L.N_LANE_STATE
        j = L.D_LANE0 + lane * L.N_LANE_DISC
        row[SIG_RAM + lane] = x[o + L.S_XP]
        row[SIG_RAM_CMD + lane] = d[j + L.DL_XP_CMD]
        row[SIG_LVDT + lane] = d[j + L.DL_LVDT_SAMPLE]
        row[SIG_P1 + lane] = x[o + L.S_P1]
        row[SIG_P2 + lane] = x[o + L.S_P2]
        row[SIG_SPOOL + lane] = x[o + L.S_SPOOL_X]
        row[SIG_CURRENT + lane] = x[o + L.S_CURRENT]
        row[SIG_DAC + lane] = d[j + L.DL_DAC_CURRENT]
        row[SIG_LOAD + lane] = aux[L.A_LOAD + lane]
        row[SIG_SUPPLY_FLOW + lane] = aux[L.A_SUPPLY_FLOW + lane]
        row[SIG_INLET_P + lane] = x[o + L.S_INLET_P]
        row[SIG_RETURN_P + lane] = x[o + L.S_RETURN_P]
        row[SIG_SUPPLY_P + lane] = x[o + L.S_SUPPLY_P]
        row[SIG_COIL_CURRENT + lane] = aux[L.A_COIL_CURRENT + lane]
        row[SIG_LVDT_SENSOR + lane] = lp[lane, L.LP_LVDT_GAIN] * x[o + L.S_LVDT] + lp[lane, L.LP_LVDT_BIAS]
        row[SIG_MODE + lane] = mode_select_position(t, d[j + L.DL_PASSIVATED_AT], switch_time_s)
    row[SIG_FORCE_FIGHT] = aux[L.A_LOAD] - aux[L.A_LOAD + 1]
    row[SIG_SPAR_DEG] = -aux[L.A_SPAR_ANGLE] * 180.0 / math.pi


@njit(cache=True, error_model="numpy")
def first_invalid(x, gp):
    """Index of the first state that is non-finite or outside its physical range (pressures within
    [GP_VALID_P_MIN, GP_VALID_P_MAX], rams within the stroke +-0.25 in, surface within +-90 deg);
    -1 when the state is valid. A fixed-step explicit integration that goes unstable lands here."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return i
    for lane in range(2):
        o = lane * L.N_LANE_STATE
        for s in (L.S_SUPPLY_P, L.S_INLET_P, L.S_RETURN_P, L.S_P1, L.S_P2):
            if x[o + s] < gp[L.GP_VALID_P_MIN] or x[o + s] > gp[L.GP_VALID_P_MAX]:
                return o + s
        if x[o + L.S_XP] > gp[L.GP_XP_MAX] + 0.25 or x[o + L.S_XP] < gp[L.GP_XP_MIN] - 0.25:
            return o + L.S_XP
    if abs(x[L.S_THETA]) > 0.5 * math.pi:
        return L.S_THETA
    return -1


@njit(cache=True, error_model="numpy")
def advance_frames(x, d, lp, gp, kin, fat, fat_model, theta_cmd_deg, hinge_moment_inlbf, dx, aux, work, out,
                   decimation, out_start):
    """Run ``len(theta_cmd_deg)`` computer frames; command and hinge moment are given per frame.

    ``fat`` (N_FATIGUE, k) rainflow states and ``fat_model`` (N_FATIGUE, MODEL_SIZE) damage models
    of the four rupture points (fatigue.py; rows FAT_ROD/FAT_LUG per lane, layout.py): the reaction
    loads are fed to them every gp[GP_FATIGUE_DECIMATION] sub-steps; pass (0, k) arrays to skip.
    Records one row of signals every ``decimation`` sub-steps into ``out`` from row ``out_start``
    (pass an empty (0, N_SIG) array to record nothing). Returns (status, rows_written): status is -1
    when all went well, else the index of the first invalid state (first_invalid; the frame is in
    d[D_FRAME]).
    """
    nsub = int(gp[L.GP_SUBSTEPS])
    dt = gp[L.GP_DT]
    dt2 = dt * dt
    n_state = x.shape[0]
    method = gp[L.GP_INTEGRATOR]  # 0: symplectic Euler, 1: Heun, 2: RK4
    euler = method == 0.0
    n_frames = theta_cmd_deg.shape[0]
    row = out_start
    n_rows = out.shape[0]
    fat_every = int(gp[L.GP_FATIGUE_DECIMATION])
    track_fatigue = fat.shape[0] == L.N_FATIGUE
    for k in range(n_frames):
        computer_frame(x, d, lp, gp, theta_cmd_deg[k])
        frame = d[L.D_FRAME]
        hm = hinge_moment_inlbf[k]
        fat_phase = (int(frame) * nsub) % fat_every  # sub-steps since the last fatigue sample, mod fat_every
        for j in range(nsub):
            step = int(frame) * nsub + j
            t = step * dt
            if decimation > 0 and row < n_rows and step % decimation == 0:
                # aux of the state at the start of this sub-step
                derivatives(x, d, lp, gp, kin, t, hm, dx, aux)
                record(x, d, lp, aux, t, out[row], gp[L.GP_MSV_SWITCH_TIME])
                row += 1
            if euler:
                # Semi-implicit (symplectic) Euler, one derivative evaluation: the rates advance
                # first and the positions integrate the new rates (piston, surface, armature, spool
                # chain xv' = v, v' = a, a' = jerk), so the undamped armature mode (~760 Hz) stays
                # neutrally stable; pressures and filters are forward Euler. Written out here: a
                # function call per sub-step measurably costs more than the step itself.
                _derivatives_inlined(x, d, lp, gp, kin, t, hm, dx, aux)
                for i in range(n_state):
                    x[i] += dt * dx[i]
                for lane in range(2):
                    o = lane * L.N_LANE_STATE
                    x[o + L.S_XP] += dt2 * dx[o + L.S_VP]
                    x[o + L.S_ARM_ANGLE] += dt2 * dx[o + L.S_ARM_RATE]
                    x[o + L.S_SPOOL_V] += dt2 * dx[o + L.S_SPOOL_A]
                    x[o + L.S_SPOOL_X] += dt2 * (dx[o + L.S_SPOOL_V] + dt * dx[o + L.S_SPOOL_A])
                x[L.S_THETA] += dt2 * dx[L.S_OMEGA]
            else:
                substep_runge_kutta(x, d, lp, gp, kin, t, hm, aux, work, 2 if method == 1.0 else 4)
            _after_step(x, d, lp, gp, kin)
            if track_fatigue and fat_phase == 0:
                # reaction loads Fr1, Fr2 at the start of the sub-step (aux of its derivative call)
                for r in range(L.N_FATIGUE):
                    rainflow_push(fat[r], aux[L.A_LOAD + r // 2], fat_model[r])
            fat_phase += 1
            if fat_phase == fat_every:
                fat_phase = 0
        d[L.D_FRAME] = frame + 1.0
        bad = first_invalid(x, gp)
        if bad >= 0:
            return bad, row - out_start
    return -1, row - out_start


def new_work():
    """Scratch arrays of advance_frames: (dx, aux, work)."""
    return np.zeros(L.N_STATE), np.zeros(L.N_AUX), np.zeros((6, L.N_STATE))


NO_FATIGUE = (np.zeros((0, 1)), np.zeros((0, 1)))  # pass as (fat, fat_model) to skip the counters


@njit(cache=True, error_model="numpy", parallel=True)
def advance_batch(x, d, lp, gp, kin, fat, fat_model, cmd, hm, dx, aux, work, out, decimation, status):
    """advance_frames for a batch of plants (leading axis), in parallel across the cores (prange):
    plant i on its own rows of every array; status[i] as advance_frames returns it."""
    for i in prange(x.shape[0]):
        s, _rows = advance_frames(x[i], d[i], lp[i], gp, kin[i], fat[i], fat_model, cmd[i], hm[i], dx[i], aux[i],
                                  work[i], out[i], decimation, 0)
        status[i] = s


@njit(cache=True, error_model="numpy")
def advance_batch_serial(x, d, lp, gp, kin, fat, fat_model, cmd, hm, dx, aux, work, out, decimation, status):
    """advance_batch one plant after the other (a batch of one, or a subset). A separate function,
    not a second compile of the same one: numba's cache would give both the same entry."""
    for i in range(x.shape[0]):
        s, _rows = advance_frames(x[i], d[i], lp[i], gp, kin[i], fat[i], fat_model, cmd[i], hm[i], dx[i], aux[i],
                                  work[i], out[i], decimation, 0)
        status[i] = s
