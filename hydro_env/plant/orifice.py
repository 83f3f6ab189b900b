"""Regularised turbulent orifice law shared by every fixed and variable orifice (eq 3.9).

q = Cd * A * sqrt(2 |dp| / rho) * sign(dp) has an infinite slope at dp = 0, which a fixed-step
explicit integrator cannot take. As in Modelica (regRoot), Simscape and Hopsan, the law is given a
laminar slope near zero:

    q = Cd * A * sqrt(2/rho) * dp / sqrt(|dp| + p_tr)

With p_tr = 1 psi the flow at the EHSV's working drop (~1450 psi) is 0.03 % below the square-root
law, and the slope at dp = 0 is finite (Cd A sqrt(2/rho) / sqrt(p_tr)).
"""
import math

from numba import njit


@njit(cache=True, inline="always")
def orifice_flow_in3_s(cd, area_in2, dp_psi, sqrt_2_over_rho, p_transition_psi):
    """Signed flow through a fixed orifice, in3/s (eq 3.9, regularised)."""
    return cd * area_in2 * sqrt_2_over_rho * dp_psi / math.sqrt(abs(dp_psi) + p_transition_psi)
