"""Damage map: where each OMF type becomes damaging at the surface fixture lug (docs/damage_map.md).

The thesis (4.3.1, Run_EF.m) sweeps one case, an electrical "solid" OMF of 100 mA square on
actuator 1. This module runs the same sweep (``evaluate.model.omf_sweeps.run_sweep``: actuator 1, command 0,
no load, steady-state per-period peaks) for

* electrical_solid, 100 mA square (the thesis case, for reference);
* electrical_liquid, sine, 0.25 .. 8 mA (the oscillation added to the normal servo current);
* lvdt_solid and lvdt_liquid, sine, 0.002 .. 0.2 in (the ram-position sample replaced by / offset
  with the oscillation);
* spring_rupture: self-excited (frequency and amplitude unused), one point at its own frequency,

on a log-spaced frequency grid (denser around the coupled resonance). At each point the lug's peak tension is reduced by the cycle's R
(Seq = Smax (1 - R)^m, as ``omf_rows`` does) and divided by the stress the S-N curve allows at
that cycle rate (``allowable_stresses``: 10 % of life per 1-hour flight, scatter factor 4). A
ratio above 1 is "damaging"; ``bands_above`` gives the frequency bands.

Run: ``PYTHONPATH=. python -c "from evaluate.model.damage_map import main; main()"`` (from the repo root).
"""
from __future__ import annotations

import math
import os
import sys
import time

import numpy as np

from hydro_env import calibrated
from hydro_env import fatigue as F

from .omf_sweeps import bands_above, lug_ratio, rod_ratio, run_sweep, sweep_point
from ..outputs import atomic_write_json, check_output_dir, check_output_path


def default_freqs() -> np.ndarray:
    """40 log-spaced points 0.1 .. 100 Hz (13 per decade: 0.1, 1, 10 and 100 Hz are on the grid) plus
    1 Hz steps over 47 .. 63 Hz: the coupled surface/actuator resonance, where the thesis case has its
    second lug band (51.6 .. 58.3 Hz on Run_EF's 0.5 Hz grid), narrower than the log grid's step
    (49.2 -> 58.8 Hz would step over it). Log points within 0.5 Hz of a dense one are dropped."""
    log = np.round(np.geomspace(0.1, 100.0, 40), 6)
    dense = np.arange(47.0, 63.01, 1.0)
    keep = [f for f in log if np.min(np.abs(dense - f)) > 0.5]
    return np.array(sorted(keep + list(dense)))


DEFAULT_FREQS_HZ = default_freqs()
ELECTRICAL_LIQUID_MA = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
# Kp = 30 mA/in x 1.43 (calibration): the 8 mA current limit is reached at ~0.19 in of position
# error, and in the force fight with the healthy actuator the failed ram never gets much beyond
# +-0.2 in (loads ~5,500 lbf, the same as the 100 mA hardover): 0.2 in is "full authority".
LVDT_IN = (0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2)
THESIS_CASE = ("electrical_solid", "square", "mA", (100.0,))
CASES = (
    THESIS_CASE,
    ("electrical_liquid", "sine", "mA", ELECTRICAL_LIQUID_MA),
    ("lvdt_solid", "sine", "in", LVDT_IN),
    ("lvdt_liquid", "sine", "in", LVDT_IN),
)
MAP_KINDS = ("electrical_liquid", "lvdt_solid", "lvdt_liquid")  # the figure's panels
SPRING_PROBE_HZ = 0.5  # window of the probe run that finds the spring rupture's own frequency


# ------------------------------------------------------------------ stress ratios
def budget_time_s(point: dict) -> float:
    """Seconds of this steady oscillation that use the whole per-flight budget at the lug (10 % of
    life, scatter factor 4 on cycles): budget * N(Smax, R) / (scatter * f); inf for no damage."""
    (_rc, _rp), (lug_curve, _lp) = F.thesis_rupture_points()
    if point["lug_stress_ksi"] <= 0.0:
        return math.inf
    n = F.cycles_to_failure(lug_curve, point["lug_stress_ksi"], point["lug_r"])
    return F.BUDGET_PER_FLIGHT * n / (F.SCATTER_FACTOR * point["freq_hz"])


def smallest_damaging(amplitudes, ratio) -> tuple[np.ndarray, np.ndarray]:
    """Per frequency (columns of ``ratio``, rows = ``amplitudes`` ascending): the smallest grid
    amplitude whose ratio exceeds 1 (nan: none on the grid) and the threshold amplitude
    interpolated linearly in log(amplitude) against log(ratio) between that amplitude and the one
    below it (nan when there is none below, i.e. already damaging at the grid's first amplitude,
    or when the one below carries no load at all, ratio 0)."""
    a = np.asarray(amplitudes, float)
    r = np.atleast_2d(np.asarray(ratio, float))
    if r.shape[0] != a.size:
        raise ValueError(f"ratio has {r.shape[0]} rows, amplitudes {a.size}")
    if np.any(np.diff(a) <= 0):
        raise ValueError("amplitudes must be strictly increasing")
    n_f = r.shape[1]
    smallest = np.full(n_f, np.nan)
    threshold = np.full(n_f, np.nan)
    for j in range(n_f):
        hit = np.flatnonzero(r[:, j] > 1.0)
        if not hit.size:
            continue
        i = hit[0]
        smallest[j] = a[i]
        if i > 0 and r[i - 1, j] > 0.0:
            l0, l1 = math.log(r[i - 1, j]), math.log(r[i, j])  # l0 <= 0 < l1
            x = -l0 / (l1 - l0)
            threshold[j] = math.exp(math.log(a[i - 1]) + x * (math.log(a[i]) - math.log(a[i - 1])))
    return smallest, threshold


def amplitude_bands(freqs, smallest) -> list[tuple[float, float, float]]:
    """Runs of consecutive grid frequencies with the same smallest damaging amplitude:
    (first f, last f, amplitude); runs where nothing on the grid is damaging are left out."""
    f = np.asarray(freqs, float)
    s = np.asarray(smallest, float)
    out = []
    j = 0
    while j < len(f):
        k = j
        while k + 1 < len(f) and (s[k + 1] == s[j] or (np.isnan(s[k + 1]) and np.isnan(s[j]))):
            k += 1
        if not np.isnan(s[j]):
            out.append((float(f[j]), float(f[k]), float(s[j])))
        j = k + 1
    return out


# ------------------------------------------------------------------ spring rupture (self-excited)
def oscillation_frequency(t, y) -> float:
    """Mean frequency of y(t) from its interpolated mean up-crossings (nan: fewer than two)."""
    t = np.asarray(t, float)
    yy = np.asarray(y, float) - float(np.mean(y))
    i = np.flatnonzero((yy[:-1] < 0.0) & (yy[1:] >= 0.0))
    if i.size < 2:
        return math.nan
    tc = t[i] + (t[i + 1] - t[i]) * (-yy[i]) / (yy[i + 1] - yy[i])
    return float((i.size - 1) / (tc[-1] - tc[0]))


def spring_rupture_point(values: dict) -> dict:
    """The feedback-spring rupture on actuator 1: find its own oscillation frequency on a probe run
    (sweep_point's steady window, load of actuator 1), then measure it with sweep_point windowed on
    whole periods of that frequency and compare with the allowable at that frequency."""
    probe = sweep_point(values, SPRING_PROBE_HZ, "spring_rupture", 0.0, "sine", keep_trace=True)
    res = probe.pop("trace")
    t = res["time_s"]
    sel = t >= 1.0 / SPRING_PROBE_HZ
    f0 = oscillation_frequency(t[sel], res["load_lbf_1"][sel])
    if not (math.isfinite(f0) and f0 > 0):
        out = dict(probe)
        out.update(freq_hz=math.nan, oscillates=False, lug_ratio=0.0, rod_ratio=0.0, damaging=False)
        return out
    s = sweep_point(values, f0, "spring_rupture", 0.0, "sine")
    s["oscillates"] = True
    s["lug_ratio"] = float(lug_ratio([s])[0])
    s["rod_ratio"] = float(rod_ratio([s])[0])
    s["damaging"] = bool(s["lug_ratio"] > 1.0)
    s["budget_time_s"] = budget_time_s(s)
    return s


# ------------------------------------------------------------------ the map
def damage_map(freqs=None, jobs=None, progress=True, cases=CASES, values=None, spring=True) -> dict:
    """Run every (kind, amplitude) sweep and the spring rupture; see the module docstring.

    Returns {"freqs_hz", "cases": {kind: {"waveform", "unit", "amplitudes", "ratio" (n_amp x n_freq),
    "rod_ratio", "peak_load_lbf", "rows": [{"amplitude", "max_ratio", "freq_at_max_hz", "bands",
    "damaging"}]}}, "smallest_damaging": {kind: {"amplitude", "threshold"}} (per frequency),
    "spring_rupture" (or None), "elapsed_s", "jobs", "n_points"}.
    """
    values = calibrated() if values is None else values
    freqs = DEFAULT_FREQS_HZ if freqs is None else np.asarray(freqs, float)
    jobs = jobs or min(2, os.cpu_count() or 1)
    t0 = time.perf_counter()
    out_cases = {}
    n_points = 0
    for kind, waveform, unit, amps in cases:
        ratio, rods, peaks, rows = [], [], [], []
        for a in amps:
            sweep = run_sweep(values, freqs, kind=kind, amplitude=float(a), waveform=waveform, jobs=jobs,
                              progress=progress, label=f"{kind} {a:g} {unit}")
            n_points += len(sweep)
            r = lug_ratio(sweep)
            ratio.append(r)
            rods.append(rod_ratio(sweep))
            peaks.append([s["peak_load_lbf"] for s in sweep])
            k = int(np.argmax(r))
            rows.append({"amplitude": float(a), "max_ratio": float(r[k]), "freq_at_max_hz": float(freqs[k]),
                         "bands": bands_above(freqs, r), "damaging": bool(r[k] > 1.0),
                         "budget_time_at_max_s": budget_time_s(sweep[k])})
        out_cases[kind] = {"waveform": waveform, "unit": unit, "amplitudes": np.array(amps, float),
                           "ratio": np.array(ratio), "rod_ratio": np.array(rods), "peak_load_lbf": np.array(peaks),
                           "rows": rows}
    smallest = {}
    for kind, c in out_cases.items():
        a_min, thr = smallest_damaging(c["amplitudes"], c["ratio"])
        smallest[kind] = {"amplitude": a_min, "threshold": thr}
    sr = None
    if spring:
        sr = spring_rupture_point(values)
        n_points += 2
    return {"freqs_hz": np.asarray(freqs, float), "cases": out_cases, "smallest_damaging": smallest,
            "spring_rupture": sr, "elapsed_s": time.perf_counter() - t0, "jobs": jobs, "n_points": n_points}


# ------------------------------------------------------------------ report
def _fmt_bands(bands) -> str:
    return ", ".join(f"{a:.3g}-{b:.3g}" for a, b in bands) if bands else "none"


def _fmt_budget(t) -> str:
    return "inf" if not np.isfinite(t) else f"{t:.3g}"


def _fmt_amp(a) -> str:
    return "-" if not np.isfinite(a) else f"{a:g}"


def format_report(m: dict) -> str:
    lines = [f"Damage map: {m['n_points']} sweep points, {len(m['freqs_hz'])} frequencies "
             f"{m['freqs_hz'][0]:g}..{m['freqs_hz'][-1]:g} Hz, {m['jobs']} jobs, {m['elapsed_s']:.1f} s",
             "", "Lug stress ratio (Seq / allowable; > 1 = damaging) per sweep:",
             f"{'kind':<18} {'amplitude':>10} {'max ratio':>10} {'at Hz':>8} {'budget s':>9}  damaging bands (Hz)",
             "-" * 88]
    for kind, c in m["cases"].items():
        for row in c["rows"]:
            lines.append(f"{kind:<18} {row['amplitude']:>7g} {c['unit']:<2} {row['max_ratio']:>10.3g} "
                         f"{row['freq_at_max_hz']:>8.3g} {_fmt_budget(row['budget_time_at_max_s']):>9}  "
                         f"{_fmt_bands(row['bands'])}")
    lines.append("(budget s: seconds of the oscillation at the max-ratio frequency that use the 10 % per-flight "
                 "budget; > 3600 = harmless)")
    kinds = [k for k in MAP_KINDS if k in m["cases"]]
    if kinds:
        lines += ["", "Smallest damaging amplitude per frequency (grid value; interpolated threshold in brackets):",
                  f"{'f (Hz)':>8} " + " ".join(f"{k + ' (' + m['cases'][k]['unit'] + ')':>24}" for k in kinds)
                  + (f" {'100 mA solid ratio':>19}" if "electrical_solid" in m["cases"] else "")]
        solid = m["cases"].get("electrical_solid")
        for j, f in enumerate(m["freqs_hz"]):
            cells = []
            for k in kinds:
                a = m["smallest_damaging"][k]["amplitude"][j]
                thr = m["smallest_damaging"][k]["threshold"][j]
                cell = _fmt_amp(a) + (f" ({thr:.3g})" if np.isfinite(thr) else "")
                cells.append(f"{cell:>24}")
            extra = f" {solid['ratio'][0, j]:>19.3g}" if solid is not None else ""
            lines.append(f"{f:>8.3g} " + " ".join(cells) + extra)
        lines += ["", "Bands of equal smallest damaging amplitude (grid frequencies):"]
        for k in kinds:
            u = m["cases"][k]["unit"]
            b = amplitude_bands(m["freqs_hz"], m["smallest_damaging"][k]["amplitude"])
            lines.append(f"  {k}: " + ("; ".join(f"{lo:.3g}-{hi:.3g} Hz: {a:g} {u}" for lo, hi, a in b) or "never"))
    sr = m.get("spring_rupture")
    if sr is not None:
        lines += ["", "Feedback-spring rupture (self-excited):"]
        if sr["oscillates"]:
            lines.append(f"  oscillation {sr['freq_hz']:.3f} Hz, Fr1 {sr['fr1_min']:.0f}..{sr['fr1_max']:.0f} lbf, "
                         f"Fr2 {sr['fr2_min']:.0f}..{sr['fr2_max']:.0f} lbf, ram +-{sr['xp1_amplitude_in']:.3f} in, "
                         f"surface travel {sr['surface_travel_deg']:.2f} deg")
            lines.append(f"  lug {sr['lug_stress_ksi']:.2f} ksi (R {sr['lug_r']:.2f}), ratio {sr['lug_ratio']:.3g}, "
                         f"rod ratio {sr['rod_ratio']:.3g}: {'DAMAGING' if sr['damaging'] else 'harmless'} "
                         f"(budget used in {_fmt_budget(sr['budget_time_s'])} s)")
        else:
            lines.append("  no sustained oscillation")
    return "\n".join(lines)


def _edges(x):
    """Cell edges on a log axis: geometric midpoints, extended by half a step at the ends."""
    lx = np.log10(np.asarray(x, float))
    if lx.size == 1:
        return 10.0 ** np.array([lx[0] - 0.15, lx[0] + 0.15])
    mid = 0.5 * (lx[1:] + lx[:-1])
    return 10.0 ** np.concatenate([[2 * lx[0] - mid[0]], mid, [2 * lx[-1] - mid[-1]]])


def plot_map(m: dict, out_dir: str) -> list[str]:
    """docs/figures/damage_map.png (frequency x amplitude, one panel per kind) and
    damage_map_ratio.png (ratio against frequency, every sweep and the spring rupture)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm

    os.makedirs(out_dir, exist_ok=True)
    f = m["freqs_hz"]
    files = []
    kinds = [k for k in MAP_KINDS if k in m["cases"]]
    titles = {"electrical_liquid": "electrical liquid (sine, added to the servo current)",
              "lvdt_solid": "LVDT solid (sine replaces the ram position)",
              "lvdt_liquid": "LVDT liquid (sine added to the ram position)"}
    floor = -2.0
    norm = TwoSlopeNorm(vmin=floor, vcenter=0.0, vmax=0.3)
    fig, axes = plt.subplots(1, len(kinds), figsize=(4.6 * len(kinds) + 0.8, 4.6), squeeze=False,
                             constrained_layout=True)
    mesh = None
    for ax, k in zip(axes[0], kinds):
        c = m["cases"][k]
        a = c["amplitudes"]
        lr = np.log10(np.maximum(c["ratio"], 10.0 ** floor))
        mesh = ax.pcolormesh(_edges(f), _edges(a), lr, cmap="RdBu_r", norm=norm, shading="flat")
        if len(a) > 1 and np.nanmax(lr) > 0 > np.nanmin(lr):
            ax.contour(f, a, lr, levels=[0.0], colors="k", linewidths=1.6)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("OMF frequency (Hz)")
        ax.set_ylabel(f"OMF amplitude ({c['unit']})")
        ax.set_yticks(a)
        ax.set_yticklabels([f"{v:g}" for v in a])
        ax.set_title(titles.get(k, k), fontsize=9)
        if k == "electrical_liquid" and "electrical_solid" in m["cases"]:
            # the thesis case above the map: its damaging bands as a bar at a row of its own
            y = a[-1] * 1.9
            ax.set_ylim(_edges(a)[0], a[-1] * 2.6)
            ax.axhline(a[-1] * 1.41, color="0.3", lw=0.6)
            r0 = m["cases"]["electrical_solid"]["ratio"][0]
            ax.scatter(f, np.full_like(f, y), c=np.log10(np.maximum(r0, 10.0 ** floor)), cmap="RdBu_r", norm=norm,
                       marker="s", s=30, edgecolors="none")
            for lo, hi in m["cases"]["electrical_solid"]["rows"][0]["bands"]:
                ax.plot([lo, hi], [y * 1.18, y * 1.18], color="k", lw=2.5)
            ax.text(f[0] * 1.05, y * 0.78, "solid 100 mA square (thesis 4.3.1); bar = damaging", fontsize=7,
                    va="top")
            ax.set_yticks(list(a) + [y])
            ax.set_yticklabels([f"{v:g}" for v in a] + ["100\nsolid"])
    fig.colorbar(mesh, ax=axes[0].tolist(), label="log10(lug Seq / allowable); black line: ratio = 1",
                 shrink=0.95, pad=0.01, extend="both")
    fig.suptitle("Where each OMF damages the surface fixture lug (actuator 1, command 0, no load; "
                 "10 % life per 1-h flight, scatter 4)", fontsize=10)
    path = os.path.join(out_dir, "damage_map.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    files.append(path)

    fig, axes = plt.subplots(1, len(kinds), figsize=(5.0 * len(kinds), 4.0), squeeze=False, sharey=True)
    for ax, k in zip(axes[0], kinds):
        c = m["cases"][k]
        cmap = plt.get_cmap("viridis")
        for i, a in enumerate(c["amplitudes"]):
            ax.plot(f, np.maximum(c["ratio"][i], 1e-3), color=cmap(i / max(1, len(c["amplitudes"]) - 1)),
                    lw=1.3, label=f"{a:g} {c['unit']}")
        if "electrical_solid" in m["cases"]:
            ax.plot(f, np.maximum(m["cases"]["electrical_solid"]["ratio"][0], 1e-3), "k--", lw=1.2,
                    label="100 mA solid (thesis)")
        sr = m.get("spring_rupture")
        if sr is not None and sr["oscillates"]:
            ax.plot([sr["freq_hz"]], [sr["lug_ratio"]], "r*", ms=11, label="spring rupture")
        ax.axhline(1.0, color="r", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(1e-3, 10)
        ax.set_xlabel("OMF frequency (Hz)")
        ax.set_title(titles.get(k, k), fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6.5, loc="lower left", ncol=2)
    axes[0][0].set_ylabel("lug Seq / allowable")
    fig.tight_layout()
    path = os.path.join(out_dir, "damage_map_ratio.png")
    fig.savefig(path, dpi=100)
    plt.close(fig)
    files.append(path)
    return files


def main(out_dir="docs/figures", json_path=None, jobs=None, progress=True, force=False) -> int:
    """Run the map, print the tables, write the figures (and the numbers as JSON if asked)."""
    if json_path:
        check_output_path(json_path, force, "--json")
    if out_dir:
        check_output_dir(out_dir, "--out")
    m = damage_map(jobs=jobs, progress=progress)
    print(format_report(m))
    if out_dir:
        for p in plot_map(m, out_dir):
            print(f"wrote {p}")
    if json_path:
        atomic_write_json(json_path, m, indent=1)
        print(f"wrote {json_path}")
    sys.stdout.flush()
    return 0
