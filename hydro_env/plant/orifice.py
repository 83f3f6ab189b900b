"""Regularised turbulent orifice law shared by every fixed and variable orifice (eq 3.9).

q = Cd * A * sqrt(2 |dp| / rho) * sign(dp) has an infinite slope at dp = 0, which a fixed-step
explicit integrator cannot take. As in Hopsan's and Modelica's regularised square roots, the law
is kept exact for |dp| >= p_tr and replaced below it by the odd cubic that matches its value and
slope at |dp| = p_tr (a finite laminar slope 1.25 * Cd A sqrt(2/rho) / sqrt(p_tr) at zero):

    q / (Cd A sqrt(2/rho)) = sign(dp) sqrt(|dp|)                       for |dp| >= p_tr
                           = (5/4) dp / sqrt(p_tr) - (1/4) dp^3 / p_tr^(5/2)   otherwise

It costs one square root and no division (1/p_tr and sqrt(p_tr) are precomputed).
"""
from numba import njit

from .simd import all_plants, select, vabs, vsqrt


@njit(cache=True, error_model="numpy", inline="always")
def orifice_flow_in3_s(cd, area_in2, dp_psi, sqrt_2_over_rho, p_transition_psi, sqrt_p_transition, inv_p_transition):
    """Signed flow through a fixed orifice, in3/s (eq 3.9, regularised below p_transition_psi).

    Branch-free (both laws evaluated, one selected) so that it runs on eight plants at once
    (simd.py); ``sqrt_p_transition`` and ``inv_p_transition`` are precomputed (no division)."""
    k = cd * area_in2 * sqrt_2_over_rho
    a = vabs(dp_psi)
    root = k * vsqrt(a)
    turbulent = select(dp_psi < 0.0, -root, root)
    is_turbulent = a >= p_transition_psi
    if all_plants(is_turbulent):  # the usual case: no laminar branch to evaluate
        return turbulent
    u = dp_psi * inv_p_transition
    laminar = k * sqrt_p_transition * u * (1.25 - 0.25 * u * u)
    return select(is_turbulent, turbulent, laminar)
