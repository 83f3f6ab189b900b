"""Check valves: inlet (3.2.2.1.1), return (3.2.2.1.2) and anti-cavitation (3.2.2.2.1).

All three share one construction (Fig 3-16, 3-19): a poppet that opens once the pressure drop
exceeds the cracking pressure; the discharge coefficient rises linearly from 0 at dp = P_crack to
Cd_max (0.67) at dp = ratio * P_crack (ratio = 2 in the thesis), then eq 3.9. No reverse flow.
Cd = 0 at cracking makes the flow continuous, so no regularisation is needed.
"""
import math

from numba import njit


@njit(cache=True, inline="always")
def check_valve_discharge_coefficient(dp_psi, p_crack_psi, cd_max, full_open_ratio):
    """Variable discharge coefficient of Fig 3-16."""
    if dp_psi <= p_crack_psi:
        return 0.0
    frac = (dp_psi - p_crack_psi) / ((full_open_ratio - 1.0) * p_crack_psi)
    if frac > 1.0:
        frac = 1.0
    return cd_max * frac


@njit(cache=True, inline="always")
def check_valve_flow_in3_s(area_in2, p_up_psi, p_down_psi, p_crack_psi, cd_max, full_open_ratio,
                           sqrt_2_over_rho):
    """Flow from p_up to p_down through a check valve, in3/s (eq 3.9 with Fig 3-16's Cd)."""
    dp = p_up_psi - p_down_psi
    cd = check_valve_discharge_coefficient(dp, p_crack_psi, cd_max, full_open_ratio)
    if cd == 0.0:
        return 0.0
    return cd * area_in2 * sqrt_2_over_rho * math.sqrt(dp)


@njit(cache=True, inline="always")
def line_pressure_rate_psi_s(bulk_modulus_psi, volume_in3, net_flow_in3_s):
    """Continuity in a fixed volume: dP/dt = beta/V * Q_net (eq 3.10 with dV/dt = 0, eq 3.11)."""
    return bulk_modulus_psi / volume_in3 * net_flow_in3_s
