"""Oscillatory malfunctions (thesis 4.3) and the mode-select valve (thesis 2.3; not in its model).

OMF sources (4.3: "the electrical failure at the exit of the electronic system, the mechanical
rupture of the feedback spring inside the servovalve and a failure of the piston ram lvdt"), with
industry's "solid" (signal replaced) and "liquid" (oscillation added) classes
(docs/references.md#industry-anchors):

* ``ELECTRICAL_SOLID``: the servo current is replaced by sat(A * wave(f), +-Imax) (4.3.1, Fig 4-16:
  the Hardware_out block's output replaced; A = 100 mA through the 8 mA limit is a square wave).
* ``ELECTRICAL_LIQUID``: sat(i + A * wave(f), +-Imax), the oscillation added to the normal current.
* ``LVDT_SOLID`` / ``LVDT_LIQUID``: the sampled ram position (ADC) replaced by / offset with
  A * wave(f) (A in inches), so the position loop itself drives the oscillation.
* ``SPRING_RUPTURE``: the EHSV feedback spring Kf -> 0 from the onset; the armature and spool are
  then held only by their travel stops (flapper against a nozzle, spool against its end caps).

Every failure has an onset time, a lane, a frequency, an amplitude, a waveform (square, sine,
triangle) and a phase; before the onset nothing changes.

Mode-select valve (2.3): passivating a lane de-energises its servo coil at once and moves the
mode-select valve from active to damped over a switching time T_sw (a linear ramp m: 0 -> 1):
the EHSV control ports close as (1 - m) and a damping orifice of area m * A_damp joins the two
chambers. Passivation is latched.
"""
import math

from numba import njit, types
from numba.extending import overload

from . import layout as L
from .simd import WIDTH, is_vector, ld, plant_value, select, view_column, with_plant_value

NONE = 0
ELECTRICAL_SOLID = 1
ELECTRICAL_LIQUID = 2
LVDT_SOLID = 3
LVDT_LIQUID = 4
SPRING_RUPTURE = 5
FAILURE_TYPES = {"none": NONE, "electrical_solid": ELECTRICAL_SOLID, "electrical_liquid": ELECTRICAL_LIQUID,
                 "lvdt_solid": LVDT_SOLID, "lvdt_liquid": LVDT_LIQUID, "spring_rupture": SPRING_RUPTURE}

SQUARE = 0
SINE = 1
TRIANGLE = 2
WAVEFORMS = {"square": SQUARE, "sine": SINE, "triangle": TRIANGLE}


@njit(cache=True, error_model="numpy", inline="always")
def wave(t_s, onset_s, freq_hz, phase_rad, waveform):
    """Unit oscillation started at the onset: square (+1 first half period), sine, triangle."""
    u = freq_hz * (t_s - onset_s) + phase_rad / (2.0 * math.pi)
    u -= math.floor(u)
    if waveform == SQUARE:
        return 1.0 if u < 0.5 else -1.0
    if waveform == SINE:
        return math.sin(2.0 * math.pi * u)
    v = u + 0.25
    v -= math.floor(v)
    return 1.0 - 4.0 * abs(v - 0.5)


@njit(cache=True, error_model="numpy", inline="always")
def mode_select_position(t_s, passivated_at_s, switch_time_s):
    """Mode-select valve position m: 0 active, 1 damped (linear switching transient). Generic (simd.py)."""
    m = (t_s - passivated_at_s) / switch_time_s
    m = select(m > 1.0, 1.0, m)
    return select((passivated_at_s < 0.0) | (t_s <= passivated_at_s), 0.0, m)


@njit(cache=True, error_model="numpy", inline="always")
def servo_current_with_failure(current_ma, t_s, ftype, onset_s, freq_hz, amp, waveform, phase_rad, limit_ma):
    """The current into the EHSV coil for an electrical OMF (4.3.1, Fig 4-16); unchanged otherwise."""
    if t_s < onset_s:
        return current_ma
    if ftype == ELECTRICAL_SOLID:
        i = amp * wave(t_s, onset_s, freq_hz, phase_rad, waveform)
    elif ftype == ELECTRICAL_LIQUID:
        i = current_ma + amp * wave(t_s, onset_s, freq_hz, phase_rad, waveform)
    else:
        return current_ma
    if i > limit_ma:
        return limit_ma
    if i < -limit_ma:
        return -limit_ma
    return i


@njit(cache=True, error_model="numpy", inline="always")
def lvdt_sample_with_failure(sample_in, t_s, ftype, onset_s, freq_hz, amp_in, waveform, phase_rad):
    """The ADC sample of the ram position for an LVDT OMF; unchanged otherwise."""
    if t_s < onset_s:
        return sample_in
    if ftype == LVDT_SOLID:
        return amp_in * wave(t_s, onset_s, freq_hz, phase_rad, waveform)
    if ftype == LVDT_LIQUID:
        return sample_in + amp_in * wave(t_s, onset_s, freq_hz, phase_rad, waveform)
    return sample_in


def coil_current_and_feedback_spring(current_ma, feedback_spring, t_s, d, j, limit_ma):
    """The EHSV coil current and feedback-spring rate of lane block ``j`` of d under this run's
    failure (electrical OMF: the current; spring rupture: Kf = 0 from the onset). Generic: for a
    block of plants (simd.py) each plant with a failure goes through the scalar laws above."""


@overload(coil_current_and_feedback_spring, inline="always")
def _ol_coil_current(current_ma, feedback_spring, t_s, d, j, limit_ma):
    if isinstance(current_ma, types.Float):
        def scalar(current_ma, feedback_spring, t_s, d, j, limit_ma):
            ftype = ld(d, j + L.DL_FAIL_TYPE)
            onset = ld(d, j + L.DL_FAIL_ONSET)
            i = servo_current_with_failure(current_ma, t_s, ftype, onset, ld(d, j + L.DL_FAIL_FREQ),
                                           ld(d, j + L.DL_FAIL_AMP), ld(d, j + L.DL_FAIL_WAVE),
                                           ld(d, j + L.DL_FAIL_PHASE), limit_ma)
            kf = feedback_spring
            if ftype == SPRING_RUPTURE and t_s >= onset:
                kf = 0.0
            return i, kf
        return scalar
    if is_vector(current_ma):
        def per_plant(current_ma, feedback_spring, t_s, d, j, limit_ma):
            i_all = current_ma
            kf_all = feedback_spring
            for q in range(WIDTH):
                col = view_column(d, q)
                if ld(col, j + L.DL_FAIL_TYPE) != 0.0:
                    i, kf = coil_current_and_feedback_spring(plant_value(current_ma, q), plant_value(feedback_spring, q),
                                                             plant_value(t_s, q), col, j, limit_ma)
                    i_all = with_plant_value(i_all, q, i)
                    kf_all = with_plant_value(kf_all, q, kf)
            return i_all, kf_all
        return per_plant
