"""Fatigue at the two rupture points: S-N curves as data, online rainflow, Miner damage.

Thesis: Constantino, ITA 2010, section 4.3.1 (Figs 4-27 to 4-31). An oscillatory malfunction (OMF)
may use 10 % of the fatigue life in a 1-hour flight, with a scatter factor of 4 on cycles.

Rupture points, both fed by one actuator's reaction load F (lbf):

* piston rod wall, 15-5PH H1025, 0.44 in2: stress = F / 0.44 (load reverses, R = -1);
* surface fixture lug, 7050-T74 Kt = 3 stand-in: F over four sections of 0.05 in2, tension only
  (stress = max(F, 0) / 0.2), R = 0 for a load that reverses.

S-N curve form (MIL-HDBK-5J equivalent-stress fits), stresses in ksi::

    log10 N = A - B * log10(Seq),   Seq = Smax * (1 - R) ** m

with an endurance cut-off: a computed N above ``n_cutoff_cycles`` counts as infinite life (zero
damage); Smax <= 0 or R >= 1 also gives zero damage. There is no low-cycle clamp: beyond the fitted
range (roughly 1e3..1e8 cycles in the handbook figures) the fit is extrapolated.

Rainflow: the four-point method on a residue stack (ISO 12110-2, FVA guideline; the closing rule
of a-ma72/rainflow, min(B,C) >= min(A,D) and max(B,C) <= max(A,D)), fed one sample at a time. Inner range B-C closes as a full cycle when
|B-C| <= |A-B| and |B-C| <= |C-D|. On tie-free histories the full cycles equal those of the
ASTM E1049-85 three-point method (package ``rainflow``); on exact range ties ASTM counts two half
cycles with the same extremes where the four-point method counts one full cycle, so counts per
(range, mean) and the damage are the same. The residue is closed at the end as half cycles (ASTM).

State is one float64 array (``rainflow_state_new``): a header (indices ``S_*`` below) followed by
the reversal stack in counted units (ksi); a batch of n plants keeps an (n, k) array and passes
rows. The kernels allocate nothing per sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from .checks import choice, integer, number

__all__ = [
    "SNCurve", "RupturePoint",
    "sn_15_5ph_h1025_unnotched", "sn_7050_t74_die_forging_kt3",
    "point_piston_rod", "point_surface_lug",
    "cycles_to_failure", "allowable_frequency", "allowable_stress_for_frequency",
    "stress_ksi", "cycle_stress", "damage_model",
    "rainflow_state_new", "rainflow_state_reset", "rainflow_push", "rainflow_push_array",
    "rainflow_close_residue", "rainflow_cycles",
    "update_damage_rate", "budget_used", "projected_budget_used",
    "BUDGET_PER_FLIGHT", "SCATTER_FACTOR", "FLIGHT_TIME_S",
]

# Thesis 4.3.1 allowable criterion.
BUDGET_PER_FLIGHT = 0.10   # fraction of fatigue life an OMF may use in one flight
SCATTER_FACTOR = 4.0       # on cycles
FLIGHT_TIME_S = 3600.0     # 1-hour flight

# ---- damage-model array layout (float64[MODEL_SIZE]) -------------------------------------------
M_A = 0              # log10 N intercept
M_B = 1              # slope on log10 Seq_ksi
M_M = 2              # mean-stress exponent m in Seq = Smax (1-R)^m
M_R_CURVE = 3        # R of the curve's test data
M_LOG10_N_CUTOFF = 4  # log10 of the endurance cut-off
M_KIND = 5           # KIND_* below
M_AREA_IN2 = 6       # load-carrying area
M_R_FIXED = 7        # NaN: R from the cycle (lug) / the curve's R (rod); else this R
M_SCATTER = 8        # scatter factor on cycles
MODEL_SIZE = 9

KIND_REVERSED = 0    # rod: signed stress, allowable = half the curve's stress at R = -1
KIND_TENSION_ONLY = 1  # lug: stress = max(F, 0) / area
_KINDS = {"reversed_half_allowable": KIND_REVERSED, "tension_only": KIND_TENSION_ONLY}

# ---- rainflow state layout: one float64 array, header then the reversal stack -----------------
S_PENDING = 0        # running extreme since the last confirmed reversal (counted units, ksi)
S_DAMAGE = 1         # Miner sum, scatter factor included
S_DAMAGE_RATE = 2    # EMA damage rate, 1/s (update_damage_rate)
S_DAMAGE_AT_RATE = 3  # damage at the last update_damage_rate call
S_LEN = 4            # reversals on the stack
S_DIR = 5            # +1 rising, -1 falling, 0 no direction yet
S_STARTED = 6        # 1 once a first sample was seen
S_N_FULL = 7         # full cycles closed
S_N_HALF = 8         # half cycles counted (stack overflow + residue closure)
S_N_OVERFLOW = 9     # stack-overflow retirements
S_REC = 10           # write position in a record buffer (rainflow_cycles only)
S_REVERSAL = 11      # last confirmed reversal (scratch between _detect and _push_reversal)
STATE_HEADER = 12    # state[STATE_HEADER:] is the stack
MAX_STACK_SIZE = 1 << 20  # the largest stack rainflow_state_new allocates: 2**20 reversals, 8 MiB
# Counters are float64 (exact integers up to 2**53) so that the whole state is one array: a
# batch of n plants keeps an (n, STATE_HEADER + stack_size) array and passes rows.


# ---- S-N data ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class SNCurve:
    """S-N curve ``log10 N = a_log10_cycles - b_slope * log10(Smax_ksi * (1 - R)**mean_exponent_m)``.

    ``r_ratio_data`` is the stress ratio of the test data; ``n_cutoff_cycles`` the endurance cut-off
    (N above it counts as infinite life). ``source`` cites the figure; verify before use.
    """

    name: str
    a_log10_cycles: float
    b_slope: float
    mean_exponent_m: float
    r_ratio_data: float
    n_cutoff_cycles: float
    source: str

    def __post_init__(self):
        number("a_log10_cycles", self.a_log10_cycles)
        number("b_slope", self.b_slope, 0.0, lo_open=True)
        number("mean_exponent_m", self.mean_exponent_m)
        number("r_ratio_data", self.r_ratio_data, hi=1.0, hi_open=True)
        if self.n_cutoff_cycles != math.inf:  # inf: no endurance cut-off
            number("n_cutoff_cycles (or inf)", self.n_cutoff_cycles, 1.0, lo_open=True)


def sn_15_5ph_h1025_unnotched(n_cutoff_cycles: float = 1e12) -> SNCurve:
    """Piston-rod curve: 15-5PH H1025 unnotched plate, MIL-HDBK-5J Fig 2.6.7.2.8(b), R = 0.1.

    log10 Nf = 110.1 - 47.22 log10 Smax (ksi). Thesis 4.3.1 quotes R = 0.2 for this curve; the
    transcribed handbook fit says R = 0.1 (kept as data). Candidate, verify before use.
    """
    return SNCurve("15-5PH H1025 unnotched plate", 110.1, 47.22, 0.0, 0.1, n_cutoff_cycles,
                   "MIL-HDBK-5J Fig 2.6.7.2.8(b), log Nf = 110.1 - 47.22 log Smax, R = 0.1 "
                   "(as transcribed publicly; verify before use)")


def sn_7050_t74_die_forging_kt3(n_cutoff_cycles: float = 1e12) -> SNCurve:
    """Lug curve: 7050-T74 die forging, Kt = 3.0, MIL-HDBK-5J Fig 3.7.4.2.8(l).

    log10 Nf = 10.5 - 4.14 log10 Seq, Seq = Smax (1-R)^0.629 (ksi). Stand-in for the thesis's
    "7075-T74 notched Kt = 3", which the handbook does not have. Candidate, verify before use.
    """
    return SNCurve("7050-T74 die forging Kt=3", 10.5, 4.14, 0.629, 0.0, n_cutoff_cycles,
                   "MIL-HDBK-5J Fig 3.7.4.2.8(l), log Nf = 10.5 - 4.14 log Seq, "
                   "Seq = Smax (1-R)^0.629; stand-in for thesis '7075-T74 Kt=3' "
                   "(as transcribed publicly; verify before use)")


@dataclass(frozen=True)
class RupturePoint:
    """Where the actuator load becomes stress (thesis 4.3.1).

    kind ``"reversed_half_allowable"`` (rod): counted stress = F / area; a cycle with extremes
    (hi, lo) is treated as fully reversed at its peak |stress| S_peak = max(|hi|, |lo|)
    (= range/2 + |mean|) and evaluated on the curve at Smax_eq = 2 * S_peak, R = the curve's R.
    For a constant-amplitude fully reversed cycle this is exactly "allowable = half the curve's
    stress"; for any other cycle it is conservative.

    kind ``"tension_only"`` (lug): counted stress = max(F, 0) / area (compression carries nothing);
    a cycle is Smax = hi, R = lo / hi (R = 0 whenever the load reverses), unless ``r_ratio_fixed``.
    """

    name: str
    area_in2: float
    kind: str
    r_ratio_fixed: float | None
    source: str

    def __post_init__(self):
        number("area_in2", self.area_in2, 0.0, lo_open=True)
        choice("kind", self.kind, sorted(_KINDS))
        if self.r_ratio_fixed is not None:
            number("r_ratio_fixed (or None)", self.r_ratio_fixed, hi=1.0, hi_open=True)


def point_piston_rod(area_in2: float = 0.44) -> RupturePoint:
    """Piston rod wall: 1.5 in dia, 0.1 in wall, 0.44 in2; R = -1 by half the curve's stress."""
    return RupturePoint("piston rod", area_in2, "reversed_half_allowable", None,
                        "Constantino 2010, 4.3.1: rod wall 0.44 in2, half the curve's stress for R=-1")


def point_surface_lug(area_in2: float = 4 * 0.05) -> RupturePoint:
    """Surface fixture lug: two lugs x two sections (A1, A2) of 0.05 in2; tension only."""
    return RupturePoint("surface fixture lug", area_in2, "tension_only", None,
                        "Constantino 2010, 4.3.1: four sections of 0.05 in2, tension only, R = 0")


# ---- validation helpers ------------------------------------------------------------------------
def _check_budget(budget):
    number("budget", budget, 0.0, 1.0, lo_open=True)


def _check_r(r_ratio):
    number("r_ratio", r_ratio, hi=1.0, hi_open=True)


# ---- njit kernels ------------------------------------------------------------------------------
# A numba call that LLVM does not inline pays an atomic incref/decref per array argument (tens of
# ns in all), so the per-sample path is the tiny _detect (inlined) and the heavier four-point step
# (_push_reversal) runs only on reversals; the state is one array.
@numba.njit(cache=True)
def _n_cycles(model, smax_ksi, r_ratio):
    """Cycles to failure on the model's curve; inf below the endurance cut-off."""
    if smax_ksi <= 0.0 or r_ratio >= 1.0:
        return np.inf
    seq = smax_ksi * (1.0 - r_ratio) ** model[M_M]
    log_n = model[M_A] - model[M_B] * math.log10(seq)
    if log_n > model[M_LOG10_N_CUTOFF]:
        return np.inf
    return 10.0 ** log_n


@numba.njit(cache=True)
def _to_counted(model, load_lbf):
    """Load (lbf) -> the stress (ksi) that is rainflow-counted at this point."""
    if model[M_KIND] == KIND_TENSION_ONLY and load_lbf < 0.0:
        return 0.0
    return load_lbf / model[M_AREA_IN2] * 1e-3


@numba.njit(cache=True)
def _cycle_smax_r(model, hi_ksi, lo_ksi):
    """Counted-stress cycle extremes -> (Smax_ksi, R) fed to the curve (see RupturePoint)."""
    if model[M_KIND] == KIND_REVERSED:
        smax = 2.0 * max(abs(hi_ksi), abs(lo_ksi))
        r = model[M_R_CURVE]
    else:
        smax = hi_ksi
        r = lo_ksi / hi_ksi if hi_ksi > 0.0 else 0.0
    if not math.isnan(model[M_R_FIXED]):
        r = model[M_R_FIXED]
    return smax, r


@numba.njit(cache=True)
def _count(state, model, rec, record, x1, x2, count):
    """Book one (half) cycle between reversals x1, x2: Miner damage and optional record."""
    hi = max(x1, x2)
    lo = min(x1, x2)
    smax, r = _cycle_smax_r(model, hi, lo)
    state[S_DAMAGE] += count * model[M_SCATTER] / _n_cycles(model, smax, r)
    if count == 1.0:
        state[S_N_FULL] += 1.0
    else:
        state[S_N_HALF] += 1.0
    if record:
        k = int(state[S_REC])
        if 3 * k + 2 < rec.size:
            rec[3 * k] = hi - lo
            rec[3 * k + 1] = 0.5 * (x1 + x2)
            rec[3 * k + 2] = count
            state[S_REC] = k + 1


@numba.njit(cache=True)
def _push_reversal(state, model, rec, record, x):
    """Push one confirmed reversal and close full cycles by the four-point rule (ISO 12110-2).

    Stack full: the oldest residue range is retired as a half cycle (what ASTM E1049 does with a
    range that holds the start point) and the stack shifts by one.
    """
    h = STATE_HEADER
    top = h + int(state[S_LEN])          # index one past the last reversal
    if top == state.shape[0]:
        _count(state, model, rec, record, state[h], state[h + 1], 0.5)
        for i in range(h, top - 1):
            state[i] = state[i + 1]
        top -= 1
        state[S_N_OVERFLOW] += 1.0
    state[top] = x
    top += 1
    closed = 0
    while top - h >= 4:
        a = state[top - 4]
        b = state[top - 3]
        c = state[top - 2]
        d = state[top - 1]
        r_bc = abs(b - c)
        if r_bc <= abs(a - b) and r_bc <= abs(c - d):
            _count(state, model, rec, record, b, c, 1.0)
            state[top - 3] = d
            top -= 2
            closed += 1
        else:
            break
    state[S_LEN] = top - h
    return closed


@numba.njit(cache=True)
def _detect(state, x):
    """Turning-point detection on the raw stream: True when a reversal is confirmed.

    The confirmed reversal is left in state[S_REVERSAL]. Repeats are ignored; the first sample is
    the start reversal (confirmed by the next different sample); the running extreme is confirmed
    when the direction flips. Kept tiny so that numba/LLVM inline it into the sample loops.
    """
    if state[S_STARTED] == 0.0:
        state[S_STARTED] = 1.0
        state[S_PENDING] = x
        return False
    p = state[S_PENDING]
    if x == p:
        return False                   # repeats / plateaus carry no reversal
    direction = 1.0 if x > p else -1.0
    state[S_PENDING] = x
    if state[S_DIR] == direction:
        return False                   # still running in the same direction
    state[S_DIR] = direction
    state[S_REVERSAL] = p
    return True


@numba.njit(cache=True)
def _feed_block(state, model, rec, record, values, transform):
    """The sample loop: _detect, then the four-point rule on each reversal.

    transform: convert loads (lbf) to the point's counted stress first (else raw values).
    """
    closed = 0
    for k in range(values.shape[0]):
        x = _to_counted(model, values[k]) if transform else values[k]
        if _detect(state, x):
            closed += _push_reversal(state, model, rec, record, state[S_REVERSAL])
    return closed


@numba.njit(cache=True)
def _close(state, model, rec, record):
    """End of history: the pending end point is a reversal; the residue becomes half cycles."""
    d0 = state[S_DAMAGE]
    if state[S_DIR] != 0.0:
        _push_reversal(state, model, rec, record, state[S_PENDING])
    h = STATE_HEADER
    top = h + int(state[S_LEN])
    for i in range(h, top - 1):
        _count(state, model, rec, record, state[i], state[i + 1], 0.5)
    state[S_LEN] = 0.0
    state[S_DIR] = 0.0
    state[S_STARTED] = 0.0
    return state[S_DAMAGE] - d0


@numba.njit(cache=True)
def rainflow_push(state, load_lbf, model):
    """Feed one load sample (lbf); return the number of full cycles it closed.

    Converts the load to the point's counted stress, detects reversals, closes cycles by the
    four-point rule and adds their Miner damage (scatter factor included) to state[S_DAMAGE].
    No allocation. For many samples prefer rainflow_push_array (no per-sample call overhead).
    """
    if _detect(state, _to_counted(model, load_lbf)):
        return _push_reversal(state, model, state, False, state[S_REVERSAL])
    return 0


@numba.njit(cache=True)
def rainflow_push_array(state, loads_lbf, model):
    """Feed a 1-D array of load samples (e.g. one env step's sub-steps); return full cycles closed."""
    return _feed_block(state, model, state, False, loads_lbf, True)


@numba.njit(cache=True)
def rainflow_close_residue(state, model):
    """End of flight (ASTM E1049-85 5.4.4): count the end point and the residue as half cycles.

    Returns the damage added. Destructive: the counter restarts on the next sample; the damage and
    cycle counters are kept.
    """
    return _close(state, model, state, False)


@numba.njit(cache=True)
def rainflow_state_reset(state):
    """Zero a state in place (env reset: damage, rate, counters and residue)."""
    state[:] = 0.0


@numba.njit(cache=True)
def _count_array(values, state, model, rec):
    _feed_block(state, model, rec, True, values, False)
    _close(state, model, rec, True)
    return int(state[S_REC])


@numba.njit(cache=True)
def update_damage_rate(state, dt_s, tau_s):
    """Exponential moving average of the damage rate (1/s) over a time constant tau_s.

    Call once per interval dt_s: rate += alpha * (dD/dt_s - rate), alpha = 1 - exp(-dt_s/tau_s),
    dD = damage since the previous call. The mean of the rate equals the mean damage per second;
    it lags by tau_s plus the time a cycle takes to close (about one period). Returns the rate.
    """
    if not dt_s > 0.0:
        raise ValueError("dt_s must be > 0")
    if not tau_s > 0.0:
        raise ValueError("tau_s must be > 0")
    d = state[S_DAMAGE]
    dd = d - state[S_DAMAGE_AT_RATE]
    state[S_DAMAGE_AT_RATE] = d
    alpha = 1.0 - math.exp(-dt_s / tau_s)
    state[S_DAMAGE_RATE] += alpha * (dd / dt_s - state[S_DAMAGE_RATE])
    return state[S_DAMAGE_RATE]


# ---- Python API --------------------------------------------------------------------------------
def damage_model(curve: SNCurve, point: RupturePoint, scatter_factor: float = SCATTER_FACTOR):
    """Flatten curve + rupture point + scatter factor into the float64[MODEL_SIZE] kernel array."""
    number("scatter_factor", scatter_factor, 0.0, lo_open=True)
    m = np.empty(MODEL_SIZE, dtype=np.float64)
    m[M_A] = curve.a_log10_cycles
    m[M_B] = curve.b_slope
    m[M_M] = curve.mean_exponent_m
    m[M_R_CURVE] = curve.r_ratio_data
    m[M_LOG10_N_CUTOFF] = math.log10(curve.n_cutoff_cycles)
    m[M_KIND] = _KINDS[point.kind]
    m[M_AREA_IN2] = point.area_in2
    m[M_R_FIXED] = np.nan if point.r_ratio_fixed is None else point.r_ratio_fixed
    m[M_SCATTER] = scatter_factor
    return m


def _curve_model(curve, r_ratio):
    """Model array for evaluating the curve alone (R given or the curve's own)."""
    point = RupturePoint("curve only", 1.0, "tension_only", None, "")
    m = damage_model(curve, point, 1.0)
    if r_ratio is None:
        r_ratio = curve.r_ratio_data
    _check_r(r_ratio)
    return m, float(r_ratio)


def cycles_to_failure(curve: SNCurve, smax_ksi: float, r_ratio: float | None = None) -> float:
    """N at (Smax_ksi, R) on the curve (R defaults to the curve's); inf beyond the cut-off."""
    number("smax_ksi", smax_ksi)
    m, r = _curve_model(curve, r_ratio)
    return float(_n_cycles(m, float(smax_ksi), r))


def allowable_frequency(curve: SNCurve, smax_ksi: float, r_ratio: float | None = None, *,
                        budget: float = BUDGET_PER_FLIGHT,
                        scatter_factor: float = SCATTER_FACTOR,
                        flight_time_s: float = FLIGHT_TIME_S) -> float:
    """Constant-amplitude cycle frequency (Hz) that uses ``budget`` of life in one flight.

    f_allow = budget * N(S) / (scatter_factor * flight_time_s)  (thesis 4.3.1: 0.10, 4, 3600 s).
    inf below the endurance cut-off.
    """
    _check_budget(budget)
    number("scatter_factor", scatter_factor, 0.0, lo_open=True)
    number("flight_time_s", flight_time_s, 0.0, lo_open=True)
    n = cycles_to_failure(curve, smax_ksi, r_ratio)
    return budget * n / (scatter_factor * flight_time_s)


def allowable_stress_for_frequency(curve: SNCurve, freq_hz: float, r_ratio: float | None = None,
                                   *, budget: float = BUDGET_PER_FLIGHT,
                                   scatter_factor: float = SCATTER_FACTOR,
                                   flight_time_s: float = FLIGHT_TIME_S) -> float:
    """Inverse of allowable_frequency: the Smax_ksi at which cycling at freq_hz uses the budget.

    If the required life exceeds the endurance cut-off, returns the cut-off stress (any lower stress
    does no damage at all).
    """
    number("freq_hz", freq_hz, 0.0, lo_open=True)
    _check_budget(budget)
    number("scatter_factor", scatter_factor, 0.0, lo_open=True)
    number("flight_time_s", flight_time_s, 0.0, lo_open=True)
    _, r = _curve_model(curve, r_ratio)
    n_req = min(freq_hz * scatter_factor * flight_time_s / budget, curve.n_cutoff_cycles)
    seq = 10.0 ** ((curve.a_log10_cycles - math.log10(n_req)) / curve.b_slope)
    return seq / (1.0 - r) ** curve.mean_exponent_m


def stress_ksi(point: RupturePoint, load_lbf):
    """Counted stress (ksi) at the point for load(s) in lbf (lug: compression gives zero)."""
    load = np.asarray(load_lbf, dtype=np.float64)
    s = load / point.area_in2 * 1e-3
    if point.kind == "tension_only":
        s = np.maximum(s, 0.0)
    return s if s.ndim else float(s)


def cycle_stress(point: RupturePoint, curve: SNCurve, load_max_lbf: float,
                 load_min_lbf: float) -> tuple[float, float]:
    """(Smax_ksi, R) that the point feeds to the curve for one load cycle (see RupturePoint)."""
    number("load_max_lbf", load_max_lbf)
    number("load_min_lbf", load_min_lbf)
    if load_min_lbf > load_max_lbf:
        raise ValueError(f"load_min_lbf ({load_min_lbf}) must be <= load_max_lbf ({load_max_lbf})")
    m = damage_model(curve, point, 1.0)
    smax, r = _cycle_smax_r(m, _to_counted(m, float(load_max_lbf)),
                            _to_counted(m, float(load_min_lbf)))
    return float(smax), float(r)


def rainflow_state_new(stack_size: int = 128):
    """Allocate a zeroed state, float64[STATE_HEADER + stack_size] (stack of reversals at the end)."""
    integer("stack_size", stack_size, 4, MAX_STACK_SIZE)
    return np.zeros(STATE_HEADER + int(stack_size), dtype=np.float64)


_IDENTITY_POINT = RupturePoint("identity", 1e-3, "reversed_half_allowable", None, "")


def rainflow_cycles(values, stack_size: int = 128):
    """Count a whole raw history with the online counter, residue closed (for tests and tools).

    Same kernels as rainflow_push, but on the raw values (no stress conversion). Returns
    ``(full, half)``: arrays of shape (k, 2) with columns (range, mean); counts 1.0 and 0.5.
    """
    x = np.ascontiguousarray(values, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"values must be 1-D, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("values must be finite")
    state = rainflow_state_new(stack_size)
    model = damage_model(sn_15_5ph_h1025_unnotched(), _IDENTITY_POINT, 1.0)
    rec = np.zeros(3 * (x.size + 2), dtype=np.float64)
    k = _count_array(x, state, model, rec)
    rec = rec[:3 * k].reshape(k, 3)
    full = rec[rec[:, 2] == 1.0, :2]
    half = rec[rec[:, 2] == 0.5, :2]
    return full, half


def budget_used(damage: float, budget: float = BUDGET_PER_FLIGHT) -> float:
    """Fraction of the per-flight budget used: damage / budget (1.0 = allowance spent)."""
    _check_budget(budget)
    return damage / budget


def projected_budget_used(damage_rate_per_s: float, budget: float = BUDGET_PER_FLIGHT,
                          flight_time_s: float = FLIGHT_TIME_S) -> float:
    """Budget fraction a whole flight at this damage rate would use: rate * flight_time / budget."""
    _check_budget(budget)
    number("flight_time_s", flight_time_s, 0.0, lo_open=True)
    return damage_rate_per_s * flight_time_s / budget


# ---- the thesis's two rupture points per lane, for the plant kernel -------------------------------
def thesis_rupture_points():
    """(curve, point) for the rod and the lug as the thesis treats them (4.3.1). The lug's cycles take
    R = lo/hi of the clipped (tension-only) stress: a load that reverses gives R = 0, the thesis's
    value, while the small ripple cycles riding on a peak (R ~ 1) do not count as 0 -> peak cycles,
    which a fixed R = 0 would do."""
    return ((sn_15_5ph_h1025_unnotched(), point_piston_rod()), (sn_7050_t74_die_forging_kt3(), point_surface_lug()))


def kernel_damage_models(rupture_points=None, scatter_factor: float = SCATTER_FACTOR) -> np.ndarray:
    """(4, MODEL_SIZE) damage models in the kernel's row order: lane 1 rod, lane 1 lug, lane 2 rod,
    lane 2 lug (hydro_env.plant.layout FAT_*)."""
    pts = thesis_rupture_points() if rupture_points is None else rupture_points
    rows = [damage_model(curve, point, scatter_factor) for _lane in range(2) for curve, point in pts]
    return np.ascontiguousarray(np.stack(rows))


def kernel_rainflow_states(stack_size: int = 128) -> np.ndarray:
    """(4, k) fresh rainflow states, one per rupture point and lane."""
    return np.ascontiguousarray(np.stack([rainflow_state_new(stack_size) for _ in range(4)]))


@numba.njit(cache=True)
def damage_with_residue(states, models, scratch, out):
    """Damage so far of a batch of counters, the open residue counted as half cycles (as at the end
    of a flight), without disturbing the counters: states (n, 4, k), models (4, MODEL_SIZE),
    scratch (k,), out (n, 4). The closed-cycle damage alone lags a growing oscillation by up to
    ~1.5 cycles (a cycle is booked when it closes); this is the damage the structure has seen."""
    for i in range(states.shape[0]):
        for r in range(states.shape[1]):
            for j in range(states.shape[2]):
                scratch[j] = states[i, r, j]
            _close(scratch, models[r], scratch, False)
            out[i, r] = scratch[S_DAMAGE]
