"""OMF frequency sweeps (thesis 4.3.1, Run_EF.m) and the fatigue comparison (Figs 4-24..4-31).

One sweep point: an OMF on actuator 1 from t = 0, command 0, no load; the loads, the surface and
the ram are measured in the steady oscillation (whole periods after a transient of at least 1 s
or one period), not in the start-up transient (Run_EF's first-period reading is dominated by it:
docs/references.md#run-ef). The fatigue check compares, per frequency, the peak stress at each rupture
point with the stress the S-N curve allows at that cycle rate (10 % of life per 1-hour flight,
scatter factor 4: thesis 4.3.1).
"""
from __future__ import annotations

import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from hydro_env import OMF, PlantParameters, simulate
from hydro_env import fatigue as F

RUN_EF_FREQS_HZ = np.round(np.concatenate([np.arange(0.1, 0.91, 0.1), np.arange(1.0, 100.01, 0.5)]), 3)
ROD_AREA_IN2 = 0.44
LUG_AREA_IN2 = 4 * 0.05
NO_LOAD_FRACTION = 0.01  # "no load transferred": peak load below 1 % of the 1 Hz peak


def sweep_point(values: dict, freq_hz: float, kind: str = "electrical_solid", amplitude: float = 100.0,
                waveform: str = "square", keep_trace: bool = False) -> dict:
    """Steady-state peaks of one OMF on actuator 1 at one frequency."""
    p = PlantParameters(values)
    t_from = max(1.0, math.ceil(1.0 * freq_hz) / freq_hz) if freq_hz >= 1.0 else 1.0 / freq_hz
    periods = max(1, int(math.ceil(1.0 * freq_hz)))  # >= 1 s of steady oscillation
    duration = t_from + periods / freq_hz
    res = simulate(p, 0.0, 0.0, duration, decimation=10,
                   failures=[OMF(kind, 1, 0.0, freq_hz, amplitude, waveform)])
    t = res["time_s"]
    sel = t >= t_from - 1e-12
    k = np.minimum(np.floor((t[sel] - t_from) * freq_hz + 1e-9).astype(int), periods - 1)  # period index
    starts = np.flatnonzero(np.r_[True, np.diff(k) != 0])

    def per_period(sig):
        """Median over the window's whole periods of each period's max and min: the steady peak,
        robust to the beating of the backlash-limited oscillation."""
        y = sig[sel]
        return float(np.median(np.maximum.reduceat(y, starts))), float(np.median(np.minimum.reduceat(y, starts)))

    f1 = per_period(res["load_lbf_1"])
    f2 = per_period(res["load_lbf_2"])
    th = per_period(res["surface_deg"])
    x1 = per_period(res["ram_position_in_1"])
    out = {"freq_hz": float(freq_hz), "fr1_max": f1[0], "fr1_min": f1[1], "fr2_max": f2[0], "fr2_min": f2[1],
           "surface_travel_deg": th[0] - th[1], "xp1_amplitude_in": 0.5 * (x1[0] - x1[1])}
    peak = max(abs(out["fr1_max"]), abs(out["fr1_min"]), abs(out["fr2_max"]), abs(out["fr2_min"]))
    out["peak_load_lbf"] = peak
    # lug, tension only (thesis 4.3.1): the cycle runs from the peak tension down to the lowest
    # tension (0 whenever the load reverses, the thesis's R = 0); a load that does not cycle is no cycle
    lug = [(max(hi, 0.0), max(lo, 0.0)) for hi, lo in ((out["fr1_max"], out["fr1_min"]), (out["fr2_max"], out["fr2_min"]))]
    smax, smin = max(lug, key=lambda c: c[0] - c[1])
    out["lug_stress_ksi"] = smax / LUG_AREA_IN2 / 1e3
    out["lug_r"] = smin / smax if smax > 0 else 0.0
    out["rod_stress_ksi"] = peak / ROD_AREA_IN2 / 1e3
    if keep_trace:
        out["trace"] = res
    return out


def _task(args):
    return sweep_point(*args)


def run_sweep(values: dict, freqs=RUN_EF_FREQS_HZ, kind="electrical_solid", amplitude=100.0, waveform="square",
              jobs: int | None = None, progress: bool = True, label: str = "sweep") -> list[dict]:
    """The sweep across the cores, with a progress bar on stderr."""
    jobs = jobs or os.cpu_count() or 1
    args = [(values, float(f), kind, amplitude, waveform) for f in freqs]
    t0 = time.perf_counter()
    results = []
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            for i, r in enumerate(ex.map(_task, args, chunksize=2)):
                results.append(r)
                if progress:
                    _bar(label, i + 1, len(args), t0)
    else:
        for i, a in enumerate(args):
            results.append(_task(a))
            if progress:
                _bar(label, i + 1, len(args), t0)
    if progress:
        sys.stderr.write("\n")
    return results


def _bar(label, done, total, t0):
    width = 30
    k = int(width * done / total)
    sys.stderr.write(f"\r{label:<28} [{'#' * k}{'.' * (width - k)}] {done}/{total} {time.perf_counter() - t0:5.1f} s")
    sys.stderr.flush()


# ------------------------------------------------------------------ fatigue comparison (Figs 4-28, 4-31)
def allowable_stresses(freqs_hz):
    """Allowable peak stress (ksi) per frequency at the rod (half the curve's, R = -1) and the lug (R = 0)."""
    (rod_curve, _rod), (lug_curve, _lug) = F.thesis_rupture_points()
    rod = np.array([0.5 * F.allowable_stress_for_frequency(rod_curve, f) for f in freqs_hz])
    lug = np.array([F.allowable_stress_for_frequency(lug_curve, f, 0.0) for f in freqs_hz])
    return rod, lug


def bands_above(freqs, ratio):
    """Frequency bands where ratio > 1, edges interpolated linearly in log(ratio)."""
    f = np.asarray(freqs, float)
    lr = np.log(np.maximum(np.asarray(ratio, float), 1e-300))
    bands = []
    start = f[0] if lr[0] > 0 else None
    for i in range(len(f) - 1):
        a, b = lr[i], lr[i + 1]
        if a <= 0 < b:
            start = f[i] + (f[i + 1] - f[i]) * (-a) / (b - a)
        elif a > 0 >= b and start is not None:
            bands.append((start, f[i] + (f[i + 1] - f[i]) * a / (a - b)))
            start = None
    if start is not None:
        bands.append((start, f[-1]))
    return bands


def lug_ratio(sweep: list[dict]) -> np.ndarray:
    """Per sweep point: the lug's Seq = Smax (1 - R)^m (the curve's mean-stress form) over the stress
    the curve allows at that cycle rate; > 1 is damaging."""
    freqs = np.array([s["freq_hz"] for s in sweep], float)
    _rod_allow, lug_allow = allowable_stresses(freqs)
    (_rc, _rp), (lug_curve, _lp) = F.thesis_rupture_points()
    m = lug_curve.mean_exponent_m
    return np.array([s["lug_stress_ksi"] * (1.0 - s["lug_r"]) ** m for s in sweep]) / lug_allow


def rod_ratio(sweep: list[dict]) -> np.ndarray:
    """Per sweep point: the rod's peak stress over half the curve's allowable (R = -1, thesis)."""
    freqs = np.array([s["freq_hz"] for s in sweep], float)
    rod_allow, _lug_allow = allowable_stresses(freqs)
    return np.array([s["rod_stress_ksi"] for s in sweep]) / rod_allow


def omf_rows(sweep: list[dict]) -> dict[str, float]:
    """OMF1_*, OMF50_*, OMF100_*, OMF_CUTOFF and FAT_* from one electrical-OMF sweep."""
    by_f = {round(s["freq_hz"], 3): s for s in sweep}
    s1, s50, s100 = by_f[1.0], by_f[50.0], by_f[100.0]
    peak1_fr2 = max(abs(s1["fr2_max"]), abs(s1["fr2_min"]))
    rows = {
        "OMF1_FR1": max(abs(s1["fr1_max"]), abs(s1["fr1_min"])),
        "OMF1_FR2": peak1_fr2,
        "OMF1_SURF": 0.5 * s1["surface_travel_deg"],
        "OMF50_FR1": max(abs(s50["fr1_max"]), abs(s50["fr1_min"])),
        "OMF50_FR2": max(abs(s50["fr2_max"]), abs(s50["fr2_min"])),
        "OMF50_SURF": 0.5 * s50["surface_travel_deg"],
        "OMF100_XP1": s100["xp1_amplitude_in"],
        "OMF100_LOAD": max(abs(s100["fr2_max"]), abs(s100["fr2_min"])) / peak1_fr2,
    }
    freqs = np.array([s["freq_hz"] for s in sweep])
    peaks = np.array([s["peak_load_lbf"] for s in sweep])
    loaded = peaks >= NO_LOAD_FRACTION * s1["peak_load_lbf"]
    idx = np.flatnonzero(loaded)
    rows["OMF_CUTOFF"] = float(freqs[idx[-1] + 1]) if idx.size and idx[-1] + 1 < len(freqs) else math.nan
    lug = lug_ratio(sweep)
    rod = rod_ratio(sweep)
    bands = bands_above(freqs, lug)
    lo = bands[0] if bands else (math.nan, math.nan)
    hi = bands[1] if len(bands) > 1 else (math.nan, math.nan)  # the second band, whatever it is
    rows.update(FAT_LUG_LO_START=lo[0], FAT_LUG_LO_END=lo[1], FAT_LUG_HI_START=hi[0], FAT_LUG_HI_END=hi[1],
                FAT_ROD_MAX=float(np.max(rod)))
    rows["_lug_bands"] = bands
    rows["_lug_ratio"] = lug
    rows["_rod_ratio"] = rod
    rows["_freqs"] = freqs
    return rows
