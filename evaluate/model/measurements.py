"""Measurement methods of the validation report (docs/validation.md explains each).

Step metrics follow Fig 4-1 and Run_StepInput.m; frequency-response metrics use a first-order
Fourier coefficient at the excitation frequency over whole periods in steady state (4.1.2).
"""
from __future__ import annotations

import math

import numpy as np


def step_metrics(t: np.ndarray, y: np.ndarray, command: float) -> dict[str, float]:
    """Td, Tr, Tp, Ts, Mp, sse and rate of a step response y(t) from 0 (Fig 4-1, Run_StepInput.m).

    final = last sample. Td: first time |y| >= 0.5|final|. Tr: first time at 90% minus first time at
    10%. Ts: last entry into the +-2 % band (Run_StepInput resets Ts whenever y leaves it). Tp/Mp:
    the highest local maximum beyond final (in the direction of the step); Mp = 0 and Tp = nan
    when there is none. sse = |command - final|. rate = 0.8*|final| / Tr (deg/s).
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    final = y[-1]
    a = np.abs(y)
    af = abs(final)

    def first(mask):
        idx = np.flatnonzero(mask)
        return float(t[idx[0]]) if idx.size else math.nan

    td = first(a >= 0.5 * af)
    tr = first(a >= 0.9 * af) - first(a >= 0.1 * af)
    inside = (a >= 0.98 * af) & (a <= 1.02 * af)
    outside = np.flatnonzero(~inside)
    if not inside[-1]:
        ts = math.nan
    elif outside.size == 0:
        ts = float(t[0])
    else:
        ts = float(t[outside[-1] + 1])
    s = y * math.copysign(1.0, final)  # positive-going
    ds = np.diff(s)
    peaks = np.flatnonzero((ds[:-1] > 0) & (ds[1:] <= 0)) + 1
    peaks = peaks[s[peaks] > abs(final)]
    if peaks.size:
        k = peaks[np.argmax(s[peaks])]
        mp = (s[k] / abs(final) - 1.0) * 100.0
        tp = float(t[k])
    else:
        mp, tp = 0.0, math.nan
    return {"td_s": td, "tr_s": tr, "tp_s": tp, "ts_s": ts, "mp_pct": mp, "sse_deg": abs(command - final),
            "rate_deg_s": 0.8 * af / tr if tr > 0 else math.nan, "final": final}


def fourier_coefficient(t: np.ndarray, y: np.ndarray, freq_hz: float) -> complex:
    """First-order Fourier coefficient 2/T * integral y e^{-j w t} dt over the samples given.

    The samples must span whole periods (trapezoidal rule on a uniform grid, end point excluded).
    """
    w = 2 * math.pi * freq_hz
    dt = t[1] - t[0]
    n = len(t)
    return complex(2.0 / (n * dt) * np.sum(y * np.exp(-1j * w * t)) * dt)


def crossing(x: np.ndarray, y: np.ndarray, level: float, direction: int = -1, start: int = 0) -> float:
    """First x where y crosses ``level`` (direction -1: from above, +1: from below), linear interpolation."""
    for i in range(start, len(x) - 1):
        a, b = y[i] - level, y[i + 1] - level
        if (direction < 0 and a > 0 >= b) or (direction > 0 and a < 0 <= b):
            return float(x[i] + (x[i + 1] - x[i]) * a / (a - b))
    return math.nan


def interp_at(x: np.ndarray, y: np.ndarray, x0: float) -> float:
    if not math.isfinite(x0):
        return math.nan
    return float(np.interp(x0, x, y))


def closed_loop_margins(freq_hz: np.ndarray, gain_db: np.ndarray, phase_deg: np.ndarray) -> dict[str, float]:
    """Margins the thesis's way (4.1.2, Figs 4-11..4-13), read off the closed-loop response.

    BW: first frequency where the gain falls through -3 dB. GM = -gain (dB) where the phase first
    reaches -180 deg. PM = 180 + phase at the frequency where the gain falls through 0 dB
    (after its resonant peak).
    """
    f = np.asarray(freq_hz, float)
    g = np.asarray(gain_db, float)
    ph = np.unwrap(np.radians(phase_deg))
    ph = np.degrees(ph)
    bw = crossing(f, g, -3.0, -1)
    f180 = crossing(f, ph, -180.0, -1)
    gm = -interp_at(f, g, f180)
    ipk = int(np.argmax(g))
    f0 = crossing(f, g, 0.0, -1, start=ipk)
    pm = 180.0 + interp_at(f, ph, f0)
    return {"bw_hz": bw, "gm_db": gm, "pm_deg": pm, "f180_hz": f180, "f0db_hz": f0}


def resonance_peak_hz(freq_hz: np.ndarray, magnitude: np.ndarray) -> float:
    """Frequency of the resonant peak: the highest interior local maximum of the magnitude (a
    low-pass response whose static gain exceeds its resonant bump still has its bump found), refined
    by a parabola through the peak and its neighbours (in dB). nan when there is no interior maximum."""
    f = np.asarray(freq_hz, float)
    m = 20 * np.log10(np.asarray(magnitude, float))
    interior = np.flatnonzero((m[1:-1] > m[:-2]) & (m[1:-1] >= m[2:])) + 1
    if interior.size == 0:
        return math.nan
    i = int(interior[np.argmax(m[interior])])
    x0, x1, x2 = f[i - 1], f[i], f[i + 1]
    y0, y1, y2 = m[i - 1], m[i], m[i + 1]
    den = (x0 - x1) * (x0 - x2) * (x1 - x2)
    a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
    b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / den
    if a < 0:
        return float(-b / (2 * a))
    return float(f[i])
