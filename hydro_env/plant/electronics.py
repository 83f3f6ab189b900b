"""Electronic system (3.2.1): LVDT, Hardware_in (ADC), position loop, Hardware_out (DAC + servo-amp).

* LVDT (3.2.1.1): 100 Hz first-order low pass, gain Tol_LVDT, null bias NB_LVDT.
* Hardware_in (3.2.1.2): rate transition to the 500 Hz computer frame = zero-order hold.
* Rate limiter (3.2.1.3.1, Fig 3-8): delta = clamp((cmd - last)/T_ES, +-rate) * T_ES.
* Command limits [-25, +15] deg, then x(-1) for the installation convention (Fig 3-7).
* Kinematics (3.2.1.3.2, eq 3.8): Xp_cmd = sqrt(C^2 + R^2 - 2 C R cos(theta0 + theta)) - L0,
  with the nominal geometry (the computer does not know each actuator's tolerances).
* PID (3.2.1.3.3): discrete, integral path clamped (anti-windup), output clamped to +-Imax.
  Two readings of how Ki and Kd apply (docs/validation.md):
  form 0 "per sample": I += Ki*e, D = Kd*(e - e_prev);  form 1 "Simulink": I += Ki*Ts*e, D = Kd*(e - e_prev)/Ts.
  A named calibration factor (pid_output_gain) multiplies the PID output before the current limit.
* Hardware_out (3.2.1.4): DAC zero-order hold, servo-amplifier 100 Hz first-order low pass, gain Tol_SA.
"""
import math

from numba import njit


@njit(cache=True, error_model="numpy", inline="always")
def first_order_rate(input_value, state, corner_rad_s):
    """d(state)/dt of a unit-gain first-order low pass (LVDT 3.2.1.1, servo-amp 3.2.1.4)."""
    return (input_value - state) * corner_rad_s


@njit(cache=True, error_model="numpy", inline="always")
def rate_limit(command, previous, rate_limit_per_s, frame_period_s):
    """Rate limit block (3.2.1.3.1, Fig 3-8)."""
    step = rate_limit_per_s * frame_period_s
    delta = command - previous
    if delta > step:
        delta = step
    elif delta < -step:
        delta = -step
    return previous + delta


@njit(cache=True, error_model="numpy", inline="always")
def clamp(value, lo, hi):
    if value > hi:
        return hi
    if value < lo:
        return lo
    return value


@njit(cache=True, error_model="numpy", inline="always")
def ram_command_in(theta_cmd_deg, neutral_length_in, hinge_distance_in, horn_radius_in, neutral_angle_rad):
    """Kinematics block (eq 3.8) after the sign inversion of Fig 3-7: aircraft degrees -> ram inches."""
    theta = -theta_cmd_deg * math.pi / 180.0
    c, r = hinge_distance_in, horn_radius_in
    return math.sqrt(c * c + r * r - 2.0 * c * r * math.cos(neutral_angle_rad + theta)) - neutral_length_in


@njit(cache=True, error_model="numpy", inline="always")
def pid_step(error, previous_error, integral, kp, ki, kd, integral_limit, current_limit, frame_period_s,
             form, output_gain):
    """One 500 Hz step of the discrete PID (3.2.1.3.3). Returns (current_mA, new_integral)."""
    if form == 0.0:
        integral = integral + ki * error
        deriv = kd * (error - previous_error)
    else:
        integral = integral + ki * frame_period_s * error
        deriv = kd * (error - previous_error) / frame_period_s
    integral = clamp(integral, -integral_limit, integral_limit)
    u = output_gain * (kp * error + integral + deriv)
    return clamp(u, -current_limit, current_limit), integral
