"""Surface block (3.2.3, eq 3.28-3.39, Fig 3-34..3-36).

Real kinematics per actuator (eq 3.37-3.38, law of cosines, its own L0, C, R): the actuator
length L = L0 + xp gives the horn angle theta = acos((C^2 + R^2 - L^2) / (2 C R)); theta_p is
theta minus that actuator's neutral angle, and the effective arm is dL/dtheta = C R sin(theta) / L.

Backlash between theta_p and the surface (Fig 3-35) is Simulink's Backlash block: a play operator
of half-width h whose output moves only when the input pushes on an edge of the dead band.

The lug (Kl) carries the torque into a rigid spar; the actuator's own structural stiffness Ka
(lbf/in, Load_Parameters.m) is taken in series with the lug as a rotational stiffness Ka*arm^2
(docs/parameters.md): K_chain = 1 / (1/Kl + 1/(Ka*arm^2)). The spar angle is algebraic (eq 3.32),
the torques follow eq 3.28-3.30, and the surface obeys I*theta'' + Bstr*theta' - T = -HM (eq 3.36).
The reaction load on each piston is Fr = T_k / arm_k (closing the loop), FF = Fr1 - Fr2 (eq 3.39).
"""
import math

from numba import njit

from . import layout as L
from .simd import ld, ld2, select, st


@njit(cache=True, error_model="numpy", inline="always")
def law_of_cosines_angle_rad(length_in, hinge_distance_in, horn_radius_in):
    """theta = acos((C^2 + R^2 - L^2) / (2 C R)) (eq 3.38)."""
    c = (hinge_distance_in * hinge_distance_in + horn_radius_in * horn_radius_in - length_in * length_in) / (
        2.0 * hinge_distance_in * horn_radius_in)
    if c > 1.0:
        c = 1.0
    elif c < -1.0:
        c = -1.0
    return math.acos(c)


@njit(cache=True, error_model="numpy", inline="always")
def real_kinematics(xp_in, neutral_length_in, hinge_distance_in, horn_radius_in, neutral_angle_rad):
    """Actuator angle theta_p (rad, from neutral) and effective horn arm (in) for ram position xp (Fig 3-36)."""
    length = neutral_length_in + xp_in
    theta = law_of_cosines_angle_rad(length, hinge_distance_in, horn_radius_in)
    arm = hinge_distance_in * horn_radius_in * math.sin(theta) / length
    return theta - neutral_angle_rad, arm


KINEMATICS_TABLE_POINTS = 4097


def kinematics_table(neutral_length_in, hinge_distance_in, horn_radius_in, neutral_angle_rad, lug_stiffness,
                     actuator_stiffness, x_start_in, x_end_in, n=KINEMATICS_TABLE_POINTS):
    """Real kinematics (eq 3.37-3.38) and the load chain of one actuator tabulated over the ram
    position on a uniform grid. Rows: theta_p (rad), 1/arm (1/in), chain stiffness (lbf.in/rad).

    The kernel interpolates linearly instead of calling acos/sin and dividing at every derivative
    evaluation: with 4097 points over the stroke the angle error is below 1e-8 rad (a lug torque
    error below 0.02 lbf.in).
    """
    import numpy as np
    xs = np.linspace(x_start_in, x_end_in, n)
    # eq 3.37-3.38 vectorised (the same formulas as real_kinematics / series_stiffness, checked by a test)
    length = neutral_length_in + xs
    c = np.clip((hinge_distance_in ** 2 + horn_radius_in ** 2 - length ** 2) / (2.0 * hinge_distance_in * horn_radius_in),
                -1.0, 1.0)
    theta = np.arccos(c)
    arm = hinge_distance_in * horn_radius_in * np.sin(theta) / length
    tab = np.empty((3, n))
    tab[0] = theta - neutral_angle_rad
    tab[1] = 1.0 / arm
    if actuator_stiffness > 0.0:
        tab[2] = 1.0 / (1.0 / lug_stiffness + 1.0 / (actuator_stiffness * arm * arm))
    else:
        tab[2] = lug_stiffness
    return tab


@njit(cache=True, error_model="numpy", inline="always")
def kinematics_lookup(tables, lane, xp_in, x_start_in, inv_spacing):
    """Linear interpolation in lane ``lane`` of stacked kinematics_tables, shape (2, 3, n), clamped at
    its ends. Returns (theta_p rad, 1/arm 1/in, chain stiffness lbf.in/rad)."""
    u = (xp_in - x_start_in) * inv_spacing
    n = tables.shape[2]
    if u < 0.0:
        u = 0.0
    elif u > n - 1.000001:
        u = n - 1.000001
    i = int(u)
    f = u - i
    th = tables[lane, 0, i] + f * (tables[lane, 0, i + 1] - tables[lane, 0, i])
    inv_arm = tables[lane, 1, i] + f * (tables[lane, 1, i + 1] - tables[lane, 1, i])
    k_chain = tables[lane, 2, i] + f * (tables[lane, 2, i + 1] - tables[lane, 2, i])
    return th, inv_arm, k_chain


@njit(cache=True, error_model="numpy", inline="always")
def backlash_output(input_value, previous_output, half_width):
    """Play operator (Simulink Backlash, total dead band 2*half_width)."""
    gap = input_value - previous_output
    return select(gap > half_width, input_value - half_width,
                  select(gap < -half_width, input_value + half_width, previous_output))


@njit(cache=True, error_model="numpy", inline="always")
def series_stiffness(lug_stiffness_inlbf_rad, actuator_stiffness_lbf_in, arm_in):
    """Lug in series with the actuator's structural stiffness referred to the hinge (Ka*arm^2)."""
    if actuator_stiffness_lbf_in <= 0.0:  # 0 encodes 'rigid actuator' (surface block alone)
        return lug_stiffness_inlbf_rad
    ka_rot = actuator_stiffness_lbf_in * arm_in * arm_in
    return 1.0 / (1.0 / lug_stiffness_inlbf_rad + 1.0 / ka_rot)


@njit(cache=True, error_model="numpy", inline="always")
def surface_torques(theta, theta_p1, theta_p2, k1, k2, kstr):
    """Spar angle (eq 3.32) and torques T1, T2, T (eq 3.28-3.30)."""
    theta_s = (kstr * theta + k1 * theta_p1 + k2 * theta_p2) / (kstr + k1 + k2)
    return theta_s, k1 * (theta_p1 - theta_s), k2 * (theta_p2 - theta_s), kstr * (theta_s - theta)


@njit(cache=True, error_model="numpy", inline="always")
def surface_acceleration(torque_inlbf, omega, hinge_moment_inlbf, inv_inertia, damping):
    """theta'' from I*theta'' + Bstr*theta' - T = -HM (eq 3.36); inv_inertia = 1/I."""
    return (torque_inlbf - damping * omega - hinge_moment_inlbf) * inv_inertia


def natural_frequency_hz(kstr, kl1, kl2, inertia):
    """f_n = sqrt(Keq/I)/(2 pi), Keq = (1/Kstr + 1/(Kl1+Kl2))^-1 (eq 4.2-4.3)."""
    keq = 1.0 / (1.0 / kstr + 1.0 / (kl1 + kl2))
    return math.sqrt(keq / inertia) / (2.0 * math.pi)


# Half-span of the three-point fit of refit_kinematics. The ram moves less than this in one 2 ms frame
# (4 in/s at most: 0.008 in); over +-0.01 in, anywhere on the stroke, the fit's error is below 4e-9
# rad in angle and 2e-8 relative in 1/arm and stiffness, less than the 4097-point table's
# (kinematics_table: 5.5e-9 rad, 2.5e-8; tests/test_simd.py).
KINEMATICS_FIT_HALF_SPAN_IN = 0.01


@njit(cache=True, error_model="numpy", inline="always")
def _kinematics_point(xp_in, lp, lane):
    """(theta_p, 1/arm, chain stiffness) of one actuator at ram position xp: eq 3.37-3.38 exactly."""
    th, arm = real_kinematics(xp_in, ld2(lp, lane, L.LP_NEUTRAL_LENGTH), ld2(lp, lane, L.LP_HINGE_DISTANCE),
                              ld2(lp, lane, L.LP_HORN_RADIUS), ld2(lp, lane, L.LP_NEUTRAL_ANGLE))
    return th, 1.0 / arm, series_stiffness(ld2(lp, lane, L.LP_LUG_STIFFNESS), ld2(lp, lane, L.LP_ACTUATOR_STIFFNESS),
                                           arm)


@njit(cache=True, error_model="numpy", inline="always")
def refit_kinematics(d, lp, lane, xc_in):
    """Fit the quadratics of lane ``lane``'s kinematics (angle, 1/arm, stiffness) through the exact
    law of cosines (eq 3.37-3.38) at xc - h, xc, xc + h, and store them in d (layout DL_KIN_*).
    Called once per computer frame, so the sub-steps pay two multiply-adds per curve instead of
    an acos, a sin and two divisions (or a table gather, which does not vectorise across plants).
    One plant: d, lp per-plant arrays or columns (block, q) of simd.py."""
    h = KINEMATICS_FIT_HALF_SPAN_IN
    j = L.D_LANE0 + lane * L.N_LANE_DISC
    am, im, km = _kinematics_point(xc_in - h, lp, lane)
    a0, i0, k0 = _kinematics_point(xc_in, lp, lane)
    ap, ip, kp = _kinematics_point(xc_in + h, lp, lane)
    st(d, j + L.DL_KIN_XC, xc_in)
    for base, ym, y0, yp in ((L.DL_KIN_ANGLE, am, a0, ap), (L.DL_KIN_INV_ARM, im, i0, ip),
                             (L.DL_KIN_STIFFNESS, km, k0, kp)):
        st(d, j + base, y0)
        st(d, j + base + 1, (yp - ym) * (0.5 / h))
        st(d, j + base + 2, (yp - 2.0 * y0 + ym) * (0.5 / (h * h)))


@njit(cache=True, error_model="numpy", inline="always")
def kinematics_at(d, lane, xp_in):
    """(theta_p rad, 1/arm 1/in, chain stiffness lbf.in/rad) of lane ``lane`` at ram position xp,
    from this frame's quadratics (refit_kinematics). Generic: one plant or a block (simd.py)."""
    j = L.D_LANE0 + lane * L.N_LANE_DISC
    e = xp_in - ld(d, j + L.DL_KIN_XC)
    th = ld(d, j + L.DL_KIN_ANGLE) + e * (ld(d, j + L.DL_KIN_ANGLE + 1) + e * ld(d, j + L.DL_KIN_ANGLE + 2))
    ia = ld(d, j + L.DL_KIN_INV_ARM) + e * (ld(d, j + L.DL_KIN_INV_ARM + 1) + e * ld(d, j + L.DL_KIN_INV_ARM + 2))
    k = ld(d, j + L.DL_KIN_STIFFNESS) + e * (ld(d, j + L.DL_KIN_STIFFNESS + 1) + e * ld(d, j + L.DL_KIN_STIFFNESS + 2))
    return th, ia, k
