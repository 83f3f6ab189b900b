"""Cylinder: chambers (3.2.2.2.1, eq 3.20-3.25) and piston (3.2.2.2, eq 3.26-3.27).

Chambers: compressibility beta/V(xp), internal leakage P1 <-> P2 and external leakage to ambient
(0 psi) through fixed orifices, anti-cavitation valves from the return line into each chamber.
Piston: Mp*xp'' = Ap*(P1-P2) - Bp*xp' - F_friction - FL + F_stop. The K_p*x_p term of eq 3.26 is
the actuator's structural stiffness Ka, taken in series with the lug (surface.py, docs).
Friction (Ffric, Coulomb) is smoothed: F = Ffric * clamp(v / v_s, -1, 1), a viscous band of
half-width v_s around zero velocity, which does not chatter at a fixed step (docs/references.md#friction).
End stops: penalty spring Kst beyond Xpmax / Xpmin with a contact damper (Hopsan style).
"""
from numba import njit

from .simd import any_plant, select, splat


@njit(cache=True, error_model="numpy", inline="always")
def chamber_volumes_in3(v01, v02, area_in2, xp_in):
    """V1 = V01 + Ap*xp, V2 = V02 - Ap*xp (eq 3.22-3.23)."""
    return v01 + area_in2 * xp_in, v02 - area_in2 * xp_in


@njit(cache=True, error_model="numpy", inline="always")
def chamber_pressure_rate_psi_s(bulk_modulus_psi, inv_volume_per_in3, net_flow_in3_s, pressure_psi, floor_psi):
    """dP/dt = beta/V * Q_net (eq 3.24-3.25); held at the cavitation floor when below it and falling."""
    rate = bulk_modulus_psi * net_flow_in3_s * inv_volume_per_in3
    return select((pressure_psi <= floor_psi) & (rate < 0.0), 0.0, rate)


@njit(cache=True, error_model="numpy", inline="always")
def inverse_chamber_volumes_per_in3(v1_in3, v2_in3):
    """(1/V1, 1/V2) from one division."""
    r = 1.0 / (v1_in3 * v2_in3)
    return v2_in3 * r, v1_in3 * r


@njit(cache=True, error_model="numpy", inline="always")
def friction_force_lbf(velocity_in_s, friction_lbf, inv_velocity_band_s_in):
    """Smoothed Coulomb friction (3.2.2.2, Ffric): saturated viscous law, s = clamp(v / v_s, -1, 1)."""
    s = velocity_in_s * inv_velocity_band_s_in
    s = select(s > 1.0, 1.0, select(s < -1.0, -1.0, s))
    return friction_lbf * s


@njit(cache=True, error_model="numpy", inline="always")
def end_stop_force_lbf(xp_in, vp_in_s, xp_max, xp_min, stiffness, damping):
    """Structural end stops (Fig 3-33): penalty spring and contact damper beyond the stroke."""
    above = xp_in > xp_max
    below = xp_in < xp_min
    f = splat(xp_in, 0.0)
    if any_plant(above | below):
        f_hi = -stiffness * (xp_in - xp_max) - damping * vp_in_s
        f_lo = -stiffness * (xp_in - xp_min) - damping * vp_in_s
        f = select(above, select(f_hi < 0.0, f_hi, 0.0), select(below, select(f_lo > 0.0, f_lo, 0.0), 0.0))
    return f


@njit(cache=True, error_model="numpy", inline="always")
def piston_acceleration(p1, p2, vp, area, inv_mass, damping, friction, load_lbf, stop_force):
    """xp'' from eq 3.27 (stiffness term handled as series Ka, see module doc); inv_mass = 1/Mp."""
    return (area * (p1 - p2) - damping * vp - friction - load_lbf + stop_force) * inv_mass
