"""Check valves: inlet (3.2.2.1.1), return (3.2.2.1.2) and anti-cavitation (3.2.2.2.1).

All three share one construction (Fig 3-16, 3-19): a poppet that opens once the pressure drop
exceeds the cracking pressure; the discharge coefficient rises linearly from 0 at dp = P_crack to
Cd_max (0.67) at dp = ratio * P_crack (ratio = 2 in the thesis), then eq 3.9. No reverse flow.
Cd = 0 at cracking makes the flow continuous, so no regularisation is needed.
"""
from numba import njit

from .simd import any_plant, select, splat, vabs, vsqrt


def inverse_ramp_width(p_crack_psi, full_open_ratio):
    """1 / (pressure span over which Cd rises from 0 to Cd_max) = 1 / ((ratio - 1) * P_crack)."""
    return 1.0 / ((full_open_ratio - 1.0) * p_crack_psi)


@njit(cache=True, error_model="numpy", inline="always")
def check_valve_discharge_coefficient(dp_psi, p_crack_psi, cd_max, inv_ramp_width):
    """Variable discharge coefficient of Fig 3-16 (inv_ramp_width from inverse_ramp_width)."""
    frac = (dp_psi - p_crack_psi) * inv_ramp_width
    return select(dp_psi <= p_crack_psi, 0.0, cd_max * select(frac > 1.0, 1.0, frac))


@njit(cache=True, error_model="numpy", inline="always")
def check_valve_flow_in3_s(area_in2, p_up_psi, p_down_psi, p_crack_psi, cd_max, inv_ramp_width,
                           sqrt_2_over_rho):
    """Flow from p_up to p_down through a check valve, in3/s (eq 3.9 with Fig 3-16's Cd).

    Skips the square root when the valve is shut in every plant it runs on (simd.any_plant): the
    anti-cavitation valves are shut almost always."""
    dp = p_up_psi - p_down_psi
    is_open = dp > p_crack_psi
    q = splat(dp, 0.0)
    if any_plant(is_open):
        cd = check_valve_discharge_coefficient(dp, p_crack_psi, cd_max, inv_ramp_width)
        q = select(is_open, cd * area_in2 * sqrt_2_over_rho * vsqrt(vabs(dp)), 0.0)
    return q


@njit(cache=True, error_model="numpy", inline="always")
def line_pressure_rate_psi_s(beta_over_volume, net_flow_in3_s):
    """Continuity in a fixed volume: dP/dt = beta/V * Q_net (eq 3.10 with dV/dt = 0, eq 3.11)."""
    return beta_over_volume * net_flow_in3_s
