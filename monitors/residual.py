"""Analytical-redundancy residual monitor with an oscillation counter (the Airbus OFC scheme).

Idea and source: Goupil, "Oscillatory failure case detection in the A380 electrical flight control
system by analytical redundancy", Control Engineering Practice 18 (2010) and its 2011 follow-up;
Lavigne, Zolghadri, Goupil, Simon, IJCAS 2011 (see docs/references.md#industry-anchors). An on-board
simplified actuator model, driven only by what the computer knows (the servo current it commands and
the measured chamber pressure difference), estimates each ram's position; the residual = LVDT -
estimate is band-pass filtered and fed to an oscillation counter: ``n_crossings`` successive
*alternating* crossings of +-``threshold_in`` with less than ``window_s`` between consecutive
crossings declare an OMF on that lane. The lane whose residual
oscillates is the one passivated (isolation comes for free: each lane has its own model).

The model (identified on healthy ``dev`` flights, ``evaluate/benchmark/tuning.py``): an ideal-orifice servo valve
driving the ram,

    xdot_est(t) = Kv * sign(i) max(0, |i| - i_db) * sqrt(max(0, 1 - sign(i) dP / dP_max)),  i = i(t - delay)

with Kv = 0.55 in/s/mA, an overlap dead band i_db = 0.2 mA and a 6-frame (12 ms) delay (servo
amplifier, EHSV and LVDT lags lumped); least squares on the LVDT velocity of six healthy flights
(a one-off identification, the numbers are in docs/monitors.md) leaves 0.6 % of its variance
(2 % without the dead band). A slow
second-order correction (a PI observer: ``e = lvdt - x_est``, ``x_est += Ts (Kv u + b) + 1.4 w Ts e``,
``b += w^2 Ts e`` with w = ``correction_rad_s``) keeps the model error from accumulating and absorbs
the steady current the loop holds against leakage and load (the valve's null offset): the residual is
a second-order high-pass of the velocity error with that corner.

A second, independent check watches the commanded current against the pressure it produces (a
stand-in for Airbus's servo-valve current monitor, which compares commanded and measured coil current:
the coil current is not in this observation): a lane whose pressure difference keeps opposing the
current its own position loop commands (``i * dP < 0`` with ``|i| > current_check_ma`` and
``|dP| > current_check_psi``) for ``current_check_s`` within a leaky counter has a solid or liquid
current failure (or a broken feedback spring) and is passivated.

This module also holds the small helpers the other built-in monitors share: the nominal kinematics
:func:`ram_command_in`, the block filters :class:`SOSFilter`, the model :class:`ValveModel` and its
stateless velocity form :func:`valve_velocity_residual_in_s` (the learned detectors' valve-residual channels).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .base import CURRENT, DELTA_P, FRAME_PERIOD_S, LVDT, MODE, frames

# ------------------------------------------------------------------------------------------- helpers
C_IN, R_IN, L0_IN = 13.0, 4.0, 12.0  # nominal kinematics (hinge distance, horn radius, neutral length)
THETA0_RAD = math.acos((C_IN ** 2 + R_IN ** 2 - L0_IN ** 2) / (2 * C_IN * R_IN))
PISTON_AREA_IN2 = 2.0


def ram_command_in(cmd_deg) -> np.ndarray:
    """Ram command (in) from the surface command (aircraft deg, + = trailing edge down) through the
    nominal kinematics the computer uses (eq 3.8 after the sign inversion of Fig 3-7): + cmd retracts."""
    th = np.radians(np.asarray(cmd_deg, dtype=np.float64))
    return np.sqrt(C_IN ** 2 + R_IN ** 2 - 2 * C_IN * R_IN * np.cos(THETA0_RAD - th)) - L0_IN


def _biquad(kind: str, f_hz: float, q: float = 1 / math.sqrt(2), fs: float = 1 / FRAME_PERIOD_S) -> np.ndarray:
    """RBJ audio-cookbook biquad (b0 b1 b2 1 a1 a2), normalised."""
    w0 = 2 * math.pi * min(f_hz, 0.45 * fs) / fs
    alpha, cw = math.sin(w0) / (2 * q), math.cos(w0)
    if kind == "lowpass":
        b = [(1 - cw) / 2, 1 - cw, (1 - cw) / 2]
    elif kind == "highpass":
        b = [(1 + cw) / 2, -(1 + cw), (1 + cw) / 2]
    elif kind == "bandpass":  # constant 0 dB peak gain
        b = [alpha, 0.0, -alpha]
    else:
        raise ValueError(f"biquad kind {kind!r}; allowed: lowpass, highpass, bandpass")
    a0 = 1 + alpha
    return np.array([b[0] / a0, b[1] / a0, b[2] / a0, 1.0, -2 * cw / a0, (1 - alpha) / a0])


@njit(cache=True)
def _sos_block(x, sos, z):
    """Direct form II transposed cascade over a block: x (n, m) in place -> y; z (sections, 2, m)."""
    n, m = x.shape
    y = x.copy()
    for s in range(sos.shape[0]):
        b0, b1, b2, a1, a2 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]
        for k in range(n):
            for j in range(m):
                xi = y[k, j]
                yi = b0 * xi + z[s, 0, j]
                z[s, 0, j] = b1 * xi - a1 * yi + z[s, 1, j]
                z[s, 1, j] = b2 * xi - a2 * yi
                y[k, j] = yi
    return y


class SOSFilter:
    """A cascade of biquads on m parallel channels, fed block by block (state kept between blocks)."""

    def __init__(self, sections, channels: int):
        self.sos = np.ascontiguousarray(np.array(sections, dtype=np.float64).reshape(-1, 6))
        self.channels = channels
        self.reset()

    def reset(self):
        self.z = np.zeros((self.sos.shape[0], 2, self.channels))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return _sos_block(np.ascontiguousarray(x, dtype=np.float64), self.sos, self.z)


def bandpass_sections(f_lo_hz: float, f_hi_hz: float) -> list[np.ndarray]:
    """Second-order Butterworth high-pass at f_lo then low-pass at f_hi (4th-order band-pass)."""
    return [_biquad("highpass", f_lo_hz), _biquad("lowpass", f_hi_hz)]


# the on-board valve model's identified constants (module docstring); ValveModel and the learned
# detectors' valve-residual channels share them
KV_IN_S_PER_MA, DP_MAX_PSI, DELAY_FRAMES, DEADBAND_MA = 0.55, 2900.0, 6, 0.2


def valve_velocity_residual_in_s(lvdt_in, current_ma, delta_p_psi, kv_in_s_per_ma: float = KV_IN_S_PER_MA,
                                 dp_max_psi: float = DP_MAX_PSI, delay_frames: int = DELAY_FRAMES,
                                 deadband_ma: float = DEADBAND_MA):
    """One lane's valve-model velocity residual over a window, in in/s: the LVDT velocity (central
    differences, one-sided at the ends) minus the ideal-orifice valve model's velocity
    ``Kv sign(i) max(0, |i| - i_db) sqrt(max(0, 1 - sign(i) dP / dP_max))`` of the current and pressure
    ``delay_frames`` earlier (the first frame's before the window starts). Arrays (..., T), numpy.

    A stateless window function (the learned detectors' ``valve_residual`` channels): where
    :class:`ValveModel` integrates the same model against the LVDT with a slow observer, this compares
    velocities, so a window's value depends on that window only. It isolates what the lane differences
    cannot: a current failure moves the failed lane's ram without its commanded current (the residual
    of that lane oscillates), an LVDT failure shows a velocity its own loop's current does not explain
    (the failed lane's, again), while the healthy lane's model keeps explaining its own LVDT."""
    lv = np.asarray(lvdt_in, dtype=np.float32)
    i = np.asarray(current_ma, dtype=np.float32)
    dp = np.asarray(delta_p_psi, dtype=np.float32)
    v = np.gradient(lv, FRAME_PERIOD_S, axis=-1)
    d = int(delay_frames)
    if d > 0:
        pad_i = np.repeat(i[..., :1], d, axis=-1)
        pad_dp = np.repeat(dp[..., :1], d, axis=-1)
        i = np.concatenate([pad_i, i[..., :-d]], axis=-1)
        dp = np.concatenate([pad_dp, dp[..., :-d]], axis=-1)
    s = np.where(i >= 0, np.float32(1.0), np.float32(-1.0))
    u = s * np.maximum(0.0, np.abs(i) - deadband_ma) * np.sqrt(np.maximum(0.0, 1.0 - s * dp / dp_max_psi))
    return (v - kv_in_s_per_ma * u).astype(np.float32)


@njit(cache=True)
def _valve_block(lvdt, cur, dp, x_est, bias, delay_buf, kv, dp_max, l1_ts, l2_ts, ts, deadband):
    n = lvdt.shape[0]
    r = np.empty((n, 2))
    d = delay_buf.shape[0]
    for k in range(n):
        for j in range(2):
            i_del = delay_buf[0, j, 0]
            dp_del = delay_buf[0, j, 1]
            s = 1.0 if i_del >= 0 else -1.0
            u = s * max(0.0, abs(i_del) - deadband) * math.sqrt(max(0.0, 1.0 - s * dp_del / dp_max))
            e = lvdt[k, j] - x_est[j]
            x_est[j] += ts * (kv * u + bias[j]) + l1_ts * e
            bias[j] += l2_ts * e
            r[k, j] = lvdt[k, j] - x_est[j]
        for q in range(d - 1):
            delay_buf[q] = delay_buf[q + 1]
        for j in range(2):
            delay_buf[d - 1, j, 0] = cur[k, j]
            delay_buf[d - 1, j, 1] = dp[k, j]
    return r


class ValveModel:
    """Per-lane ram-position estimate from the commanded current and dP; returns LVDT - estimate."""

    def __init__(self, kv_in_s_per_ma: float = KV_IN_S_PER_MA, dp_max_psi: float = DP_MAX_PSI,
                 delay_frames: int = DELAY_FRAMES, correction_rad_s: float = 1.0, deadband_ma: float = DEADBAND_MA):
        self.deadband = float(deadband_ma)
        self.kv, self.dp_max, self.delay = float(kv_in_s_per_ma), float(dp_max_psi), max(1, int(delay_frames))
        w = float(correction_rad_s)
        self.l1_ts, self.l2_ts = 2 * 0.7 * w * FRAME_PERIOD_S, w * w * FRAME_PERIOD_S
        self.reset()

    def reset(self):
        self.x_est = np.zeros(2)
        self.bias = np.zeros(2)
        self.buf = np.zeros((self.delay, 2, 2))
        self.started = False

    def __call__(self, f: np.ndarray) -> np.ndarray:
        lvdt = np.ascontiguousarray(f[:, list(LVDT)])
        if not self.started:  # start the estimate on the first measurement
            self.x_est[:] = lvdt[0]
            self.started = True
        return _valve_block(lvdt, np.ascontiguousarray(f[:, list(CURRENT)]), np.ascontiguousarray(f[:, list(DELTA_P)]),
                            self.x_est, self.bias, self.buf, self.kv, self.dp_max, self.l1_ts, self.l2_ts,
                            FRAME_PERIOD_S, self.deadband)


@njit(cache=True)
def _oscillation_block(r, thr, state, window_frames):
    """state[j] = (last sign, count, frames since the last crossing). Returns the max count per lane."""
    out = np.zeros(2)
    for k in range(r.shape[0]):
        for j in range(2):
            state[j, 2] += 1.0
            if state[j, 2] > window_frames:
                state[j, 1] = 0.0
                state[j, 0] = 0.0
            s = 1.0 if r[k, j] > thr else (-1.0 if r[k, j] < -thr else 0.0)
            if s != 0.0 and s != state[j, 0]:
                state[j, 0] = s
                state[j, 1] += 1.0
                state[j, 2] = 0.0
            out[j] = max(out[j], state[j, 1])
    return out


def new_blocks(obs: np.ndarray, decision_frames: int | None) -> np.ndarray:
    """The frames of this step that the monitor has not seen yet: the last ``decision_frames`` rows
    (all of them when None, the env's default where window = decision = 10)."""
    f = frames(obs)
    return f if decision_frames is None else f[-decision_frames:]


# ------------------------------------------------------------------------------------------- monitor
class ResidualMonitor:
    """Model-based residual + oscillation counter per lane, plus a current/pressure consistency check.

    Parameters (defaults tuned on ``dev`` flights with ``evaluate/benchmark/tuning.py``):

    * ``threshold_in`` = 0.1: residual level (in) a crossing must pass;
    * ``n_crossings`` = 3: alternating crossings that declare an OMF;
    * ``window_s`` = 3.0: longest time between two consecutive crossings (slowest OMF counted: ~0.17 Hz);
    * ``band_hz`` = (0.15, 80): band-pass of the residual;
    * ``kv_in_s_per_ma`` = 0.55, ``dp_max_psi`` = 2900, ``delay_frames`` = 6, ``correction_rad_s`` = 1.0,
      ``deadband_ma`` = 0.2: the model;
    * ``current_check_ma`` = 2.0, ``current_check_psi`` = 800, ``current_check_s`` = 0.2: the second check
      (0 s disables it);
    * ``decision_frames`` = None: new frames per step (None: the whole observation, the env default).
    """

    name = "residual"

    def __init__(self, threshold_in: float = 0.1, n_crossings: int = 3, window_s: float = 3.0,
                 band_hz: tuple[float, float] = (0.15, 80.0), kv_in_s_per_ma: float = 0.55,
                 dp_max_psi: float = 2900.0, delay_frames: int = 6, correction_rad_s: float = 1.0,
                 deadband_ma: float = 0.2,
                 current_check_ma: float = 2.0, current_check_psi: float = 800.0, current_check_s: float = 0.2,
                 decision_frames: int | None = None):
        self.threshold_in, self.n_crossings = float(threshold_in), int(n_crossings)
        self.window_frames = float(window_s) / FRAME_PERIOD_S
        self.model = ValveModel(kv_in_s_per_ma, dp_max_psi, delay_frames, correction_rad_s, deadband_ma)
        self.filter = SOSFilter(bandpass_sections(*band_hz), 2)
        self.current_check_ma, self.current_check_psi = float(current_check_ma), float(current_check_psi)
        self.current_check_frames = float(current_check_s) / FRAME_PERIOD_S
        self.decision_frames = decision_frames
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.model.reset()
        self.filter.reset()
        self.osc = np.zeros((2, 3))
        self.fight = np.zeros(2)
        self.decided = 0
        self.last_count = np.zeros(2)

    def act(self, obs: np.ndarray) -> int:
        if self.decided:
            return self.decided
        f = new_blocks(obs, self.decision_frames)
        r = self.filter(self.model(f))
        counts = _oscillation_block(r, self.threshold_in, self.osc, self.window_frames)
        self.last_count = counts
        active = f[-1, list(MODE)] < 0.5
        lane = 0
        if np.any(counts >= self.n_crossings):
            lane = int(np.argmax(np.where(active, counts, -1))) + 1
        elif self.current_check_frames > 0:
            cur, dp = f[:, list(CURRENT)], f[:, list(DELTA_P)]
            bad = (cur * dp < 0) & (np.abs(cur) > self.current_check_ma) & (np.abs(dp) > self.current_check_psi)
            n = bad.sum(axis=0)
            self.fight = np.where(n > 0, self.fight + n, np.maximum(0.0, self.fight - len(f)))
            if np.any(self.fight >= self.current_check_frames):
                lane = int(np.argmax(self.fight)) + 1
        if lane and active[lane - 1]:
            self.decided = lane
        return self.decided
