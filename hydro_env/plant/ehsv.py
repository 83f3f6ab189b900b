"""Two-stage electro-hydraulic servovalve with force feedback (3.2.2.1.3-4, Merritt).

First stage (eq 3.13-3.15): torque motor and armature, with K_an = 0 and the nozzle term
r*P_Lp*A_N neglected as in the thesis:

    Ja * theta'' = Kt * i - (r + b) * Kf * ((r + b) * theta + xv)          (eq 3.13/3.14)
    xf = r * theta
    xv / xf = (Kqp/Av) / (s * (s^2/whp^2 + 2*zhp*s/whp + 1))               (eq 3.15)

Eq 3.15 is realised with states (xv, v = xv', a = v'):  v'' = whp^2*((Kqp/Av)*xf - v) - 2*zhp*whp*v'.

Second stage (eq 3.16-3.19, Fig 3-24..3-28): four lands, rectangular slots of width Xwidth and
opening clamp(|xv| - Xov, 0, Xlength), each with an always-open leakage orifice, plus path 5
(Ps -> Pt) always open. xv > 0 opens Ps->P1 (QL1) and P2->Pt (QL2); xv < 0 opens P1->Pt (QL3)
and Ps->P2 (QL4). Eq 3.18/3.19 as printed do not conserve mass; we use
Qs = QL1 + QL4 + QL5 and Qt = QL2 + QL3 + QL5 (docs/references.md#ehsv-mass-balance).
"""
import math

from numba import njit

from .orifice import orifice_flow_in3_s
from .simd import select


def torque_motor_gain_inlb_per_ma(armature_radius_in, air_gap_in, coil_turns, magnet_flux_maxwell):
    """Kt = 4.43e-8 * 4 * (a/g) * Nc * phi (Load_Parameters.m), read as in.lbf per mA.

    The script labels it in.lb per amp; per amp the spool would not leave its overlap
    (docs/references.md#units)."""
    return 4.43e-8 * 4.0 * (armature_radius_in / air_gap_in) * coil_turns * magnet_flux_maxwell


def pilot_stage_frequency_rad_s(bulk_modulus_psi, spool_area_in2, spool_end_volume_in3, spool_mass):
    """whp = sqrt(2*beta*Av^2/(V0p*Mv)) (eq 4.1)."""
    return math.sqrt(2.0 * bulk_modulus_psi * spool_area_in2 ** 2 / (spool_end_volume_in3 * spool_mass))


def pilot_stage_damping(whp_rad_s, kcp, spool_mass, spool_area_in2):
    """delta_hp = whp*Kcp*Mv/(2*Av^2) (below eq 3.15)."""
    return whp_rad_s * kcp * spool_mass / (2.0 * spool_area_in2 ** 2)


@njit(cache=True, error_model="numpy", inline="always")
def armature_acceleration(current_ma, theta_rad, spool_in, kt, inv_ja, r_in, b_in, kf):
    """theta'' from eq 3.13 (K_an = 0, nozzle term neglected); inv_ja = 1/Ja."""
    rb = r_in + b_in
    return (kt * current_ma - rb * kf * (rb * theta_rad + spool_in)) * inv_ja


@njit(cache=True, error_model="numpy", inline="always")
def pilot_stage_jerk(theta_rad, spool_v, spool_a, r_in, kqp_over_av, whp, zhp):
    """v'' of the pilot stage, eq 3.15 with xf = r*theta."""
    return whp * whp * (kqp_over_av * r_in * theta_rad - spool_v) - 2.0 * zhp * whp * spool_a


@njit(cache=True, error_model="numpy", inline="always")
def slot_area_in2(opening_in, overlap_in, slot_length_in, slot_width_in):
    """Open area of one rectangular slot (Fig 3-28): width * clamp(opening - Xov, 0, Xlength)."""
    o = opening_in - overlap_in
    return select(o <= 0.0, 0.0, slot_width_in * select(o > slot_length_in, slot_length_in, o))


@njit(cache=True, error_model="numpy", inline="always")
def spool_flows(xv, ps, pt, p1, p2, overlap, slot_length, slot_width, al1, al2, al3, al4, al5,
                cd, k_rho, p_tr, sqrt_p_tr, inv_p_tr, port_open):
    """Land flows QL1..QL5, in3/s, for spool position xv (eq 3.16-3.19 paths).

    ``port_open`` (1 active, 0 damped) scales the four control-port paths QL1..QL4 as the
    mode-select valve closes them (failures.py); path 5 (Ps -> Pt) stays open.
    Returns (Q1 into chamber 1, Q2 out of chamber 2, Qs from the inlet line, Qt into the return line).
    """
    a_pos = slot_area_in2(xv, overlap, slot_length, slot_width)
    a_neg = slot_area_in2(-xv, overlap, slot_length, slot_width)
    cdp = cd * port_open
    ql1 = orifice_flow_in3_s(cdp, a_pos + al1, ps - p1, k_rho, p_tr, sqrt_p_tr, inv_p_tr)  # Ps -> P1
    ql2 = orifice_flow_in3_s(cdp, a_pos + al2, p2 - pt, k_rho, p_tr, sqrt_p_tr, inv_p_tr)  # P2 -> Pt
    ql3 = orifice_flow_in3_s(cdp, a_neg + al3, p1 - pt, k_rho, p_tr, sqrt_p_tr, inv_p_tr)  # P1 -> Pt
    ql4 = orifice_flow_in3_s(cdp, a_neg + al4, ps - p2, k_rho, p_tr, sqrt_p_tr, inv_p_tr)  # Ps -> P2
    ql5 = orifice_flow_in3_s(cd, al5, ps - pt, k_rho, p_tr, sqrt_p_tr, inv_p_tr)  # Ps -> Pt
    q1 = ql1 - ql3  # eq 3.16
    q2 = ql2 - ql4  # eq 3.17
    qs = ql1 + ql4 + ql5  # eq 3.18, corrected for mass conservation
    qt = ql2 + ql3 + ql5  # eq 3.19, corrected
    return q1, q2, qs, qt
