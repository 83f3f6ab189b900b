"""Test rigs for single blocks, as the thesis ran them in 4.2: the EHSV alone (Fig 4-14) and the
surface alone (Fig 4-15). They call the same block functions as the full plant kernel.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .params import PlantParameters
from .plant import layout as L
from .plant.ehsv import armature_acceleration, pilot_stage_jerk
from .plant.surface import backlash_output, kinematics_lookup, surface_acceleration, surface_torques


@njit(cache=True, error_model="numpy")
def _ehsv_rates(t, y, out, kt, inv_ja, r, b, kf, kqp_av, whp, zhp, amp_ma, w):
    cur = amp_ma * math.sin(w * t)
    out[0] = y[1]
    out[1] = armature_acceleration(cur, y[0], y[2], kt, inv_ja, r, b, kf)
    out[2] = y[3]
    out[3] = y[4]
    out[4] = pilot_stage_jerk(y[0], y[3], y[4], r, kqp_av, whp, zhp)


@njit(cache=True, error_model="numpy")
def _ehsv_sine(kt, ja, r, b, kf, kqp_av, whp, zhp, amp_ma, freq_hz, t_end, dt, t_from):
    """RK4 on the first stage (eq 3.13-3.15) driven by i = amp*sin(wt); returns the Fourier coefficient
    of xv over [t_from, t_end) (whole periods) divided by that of the current."""
    w = 2.0 * math.pi * freq_hz
    inv_ja = 1.0 / ja
    s = np.zeros(5)  # theta, theta', xv, v, a
    y = np.zeros(5)
    k = np.zeros((4, 5))
    n = int(round(t_end / dt))
    acc_re = 0.0
    acc_im = 0.0
    cnt = 0
    for step in range(n):
        t = step * dt
        if t >= t_from:
            acc_re += s[2] * math.cos(w * t)
            acc_im -= s[2] * math.sin(w * t)
            cnt += 1
        _ehsv_rates(t, s, k[0], kt, inv_ja, r, b, kf, kqp_av, whp, zhp, amp_ma, w)
        for i in range(5):
            y[i] = s[i] + 0.5 * dt * k[0, i]
        _ehsv_rates(t + 0.5 * dt, y, k[1], kt, inv_ja, r, b, kf, kqp_av, whp, zhp, amp_ma, w)
        for i in range(5):
            y[i] = s[i] + 0.5 * dt * k[1, i]
        _ehsv_rates(t + 0.5 * dt, y, k[2], kt, inv_ja, r, b, kf, kqp_av, whp, zhp, amp_ma, w)
        for i in range(5):
            y[i] = s[i] + dt * k[2, i]
        _ehsv_rates(t + dt, y, k[3], kt, inv_ja, r, b, kf, kqp_av, whp, zhp, amp_ma, w)
        for i in range(5):
            s[i] += dt / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
    # current i = amp*sin(wt) has coefficient -j*amp
    re = 2.0 * acc_re / cnt
    im = 2.0 * acc_im / cnt
    cre, cim = 0.0, -amp_ma
    den = cre * cre + cim * cim
    return (re * cre + im * cim) / den, (im * cre - re * cim) / den


def ehsv_frequency_response(params: PlantParameters, freqs_hz, amplitude_ma: float = 1.0, lane: int = 0,
                            dt: float = 1e-5):
    """Spool position / current of the EHSV alone (Fig 4-14): returns (|xv/i| in/mA, phase deg)."""
    g, lp = params.glob, params.lane
    mags, phases = [], []
    for f in freqs_hz:
        settle = max(0.1, 3.0 / f)  # > 10 time constants of the first-stage loop (1/113.7 s)
        periods = max(2, int(math.ceil(0.1 * f)))
        t_from = math.ceil(settle * f) / f
        t_end = t_from + periods / f
        re, im = _ehsv_sine(g[L.GP_KT], g[L.GP_JA], g[L.GP_FLAPPER_R], g[L.GP_SPOOL_B], lp[lane, L.LP_FEEDBACK_SPRING],
                            g[L.GP_KQP_AV], g[L.GP_WHP], g[L.GP_ZHP], amplitude_ma, f, t_end, dt, t_from)
        mags.append(math.hypot(re, im))
        phases.append(math.degrees(math.atan2(im, re)))
    return np.array(mags), np.array(phases)


@njit(cache=True, error_model="numpy")
def _surface_sine(lp, gp, kin, amp_in, freq_hz, t_end, dt, t_from, damping):
    """Both rams driven with xp = amp*sin(wt) into the surface block alone (3.2.3); RK4 on (theta, omega).

    Returns the Fourier coefficient of the surface angle (rad) over [t_from, t_end) per inch of ram."""
    w = 2.0 * math.pi * freq_hz
    th = 0.0
    om = 0.0
    bl1 = 0.0
    bl2 = 0.0
    n = int(round(t_end / dt))
    acc_re = 0.0
    acc_im = 0.0
    cnt = 0
    kstr = gp[L.GP_SURF_STIFFNESS]
    inertia = gp[L.GP_SURF_INERTIA]
    kl1 = lp[0, L.LP_LUG_STIFFNESS]
    kl2 = lp[1, L.LP_LUG_STIFFNESS]
    x0 = gp[L.GP_KIN_X0]
    inv_h = gp[L.GP_KIN_INV_H]
    ka = np.zeros(4)
    kb = np.zeros(4)
    for step in range(n):
        t = step * dt
        if t >= t_from:
            acc_re += th * math.cos(w * t)
            acc_im -= th * math.sin(w * t)
            cnt += 1
        for st in range(4):
            if st == 0:
                tt, y0, y1 = t, th, om
            elif st == 1:
                tt, y0, y1 = t + 0.5 * dt, th + 0.5 * dt * ka[0], om + 0.5 * dt * kb[0]
            elif st == 2:
                tt, y0, y1 = t + 0.5 * dt, th + 0.5 * dt * ka[1], om + 0.5 * dt * kb[1]
            else:
                tt, y0, y1 = t + dt, th + dt * ka[2], om + dt * kb[2]
            xp = amp_in * math.sin(w * tt)
            p1, _ia1, _k1 = kinematics_lookup(kin, 0, xp, x0, inv_h)
            p2, _ia2, _k2 = kinematics_lookup(kin, 1, xp, x0, inv_h)
            b1 = backlash_output(p1, bl1, lp[0, L.LP_BACKLASH_HALF])
            b2 = backlash_output(p2, bl2, lp[1, L.LP_BACKLASH_HALF])
            _ts, _t1, _t2, tq = surface_torques(y0, b1, b2, kl1, kl2, kstr)
            ka[st] = y1
            kb[st] = surface_acceleration(tq, y1, 0.0, 1.0 / inertia, damping)
        th += dt / 6.0 * (ka[0] + 2 * ka[1] + 2 * ka[2] + ka[3])
        om += dt / 6.0 * (kb[0] + 2 * kb[1] + 2 * kb[2] + kb[3])
        xp = amp_in * math.sin(w * (t + dt))
        p1, _ia1, _k1 = kinematics_lookup(kin, 0, xp, x0, inv_h)
        p2, _ia2, _k2 = kinematics_lookup(kin, 1, xp, x0, inv_h)
        bl1 = backlash_output(p1, bl1, lp[0, L.LP_BACKLASH_HALF])
        bl2 = backlash_output(p2, bl2, lp[1, L.LP_BACKLASH_HALF])
    re = 2.0 * acc_re / cnt
    im = 2.0 * acc_im / cnt
    # ram xp = amp*sin(wt): coefficient -j*amp
    return -im / amp_in, re / amp_in


def surface_frequency_response(params: PlantParameters, freqs_hz, amplitude_in: float = 0.1,
                               damping_inlbf_s_per_rad: float | None = None, dt: float = 1e-5):
    """Surface angle / ram position of the surface block alone (Fig 4-15): (|theta/xp| rad/in, phase deg).

    The rams are the surface block's inputs, so the actuator's own stiffness Ka is not in this rig.
    """
    g, lp = params.glob, params.lane
    damping = g[L.GP_SURF_DAMPING] if damping_inlbf_s_per_rad is None else damping_inlbf_s_per_rad
    mags, phases = [], []
    for f in freqs_hz:
        t_from = math.ceil(0.5 * f) / f
        t_end = t_from + max(2, int(math.ceil(0.1 * f))) / f
        re, im = _surface_sine(lp, g, params.kin, amplitude_in, f, t_end, dt, t_from, damping)
        mags.append(math.hypot(re, im))
        phases.append(math.degrees(math.atan2(im, re)))
    return np.array(mags), np.array(phases)
