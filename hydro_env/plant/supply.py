"""Hydraulic supply (section 3.1, Fig 3.1).

Ps_out = Ps - K_Supply * Qs (eq 3.7, laminar line loss proportional to flow), passed through a
first-order "fluid inertia" low pass. The thesis gives no time constant. A line of inertance
I = rho*L/A in series with the resistance K_Supply is a first-order lag of tau = I / K_Supply:
for L = 200 in of 0.25 in bore tubing, I = 8.965e-5*200/0.049 = 0.37 psi.s2/in3 and
tau = 0.37/75 = 4.9 ms. We use tau = 5 ms (docs/parameters.md). The return pressure is constant.
"""
from numba import njit


@njit(cache=True, error_model="numpy", inline="always")
def supply_pressure_rate_psi_s(supply_pressure_psi, loss_gain_psi_s_per_in3, supply_flow_in3_s,
                               filtered_pressure_psi, inv_fluid_inertia_tau):
    """d(Ps_out)/dt of the fluid-inertia low pass (3.1); inv_fluid_inertia_tau = 1/tau, 1/s."""
    target = supply_pressure_psi - loss_gain_psi_s_per_in3 * supply_flow_in3_s
    return (target - filtered_pressure_psi) * inv_fluid_inertia_tau
