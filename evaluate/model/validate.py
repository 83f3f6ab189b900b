"""Validation report: the thesis's published results recomputed.

The rows (ids, units, published values, bands) are the contract described in
docs/references.md#validation-contract; this module's ``ROWS`` is where the table lives.

Every row is computed twice: with the thesis parameters read literally ("literal") and with the one
named calibration of the loop speed (``hydro_env.params.CALIBRATION``, fitted on the nominal
STEP_P15_*, STEP_M25_* and FR_* rows only). ``value`` and ``pass`` refer to the calibrated model;
``literal_value`` is printed beside it. Methods: docs/validation.md.
"""
from __future__ import annotations

import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from hydro_env import PlantParameters, calibrated, simulate, thesis_force_fight, thesis_nominal
from hydro_env.plant.surface import natural_frequency_hz
from hydro_env.rigs import ehsv_frequency_response, surface_frequency_response

from ..outputs import atomic_write_json, check_output_dir, check_output_path
from . import measurements
from .omf_sweeps import omf_rows, run_sweep, sweep_point


# (id, unit, thesis value as published, band): the validation contract
# (docs/references.md#validation-contract); tests/test_validation.py cross-checks it against the
# project's external validation notes when they are present beside the checkout
ROWS = [
    ("STEP_P15_TR", "s", "0.299", (0.27, 0.33)),
    ("STEP_P15_TD", "s", "0.221 (0.187 + 0.034)", (0.20, 0.245)),
    ("STEP_P15_MP", "%", '"very low"', (0.0, 2.5)),
    ("STEP_M25_TR", "s", "0.500", (0.45, 0.55)),
    ("STEP_M25_TD", "s", "0.348 (0.313 + 0.035)", (0.32, 0.38)),
    ("STEP_P15_OPP_RATE", "deg/s", "40.3", (36.0, 44.0)),
    ("STEP_P15_OPP_TD", "s", "0.248 (0.187 + 0.061)", (0.22, 0.28)),
    ("STEP_P15_OPP_MP", "%", "0", (0.0, 0.5)),
    ("STEP_P15_OPP_SSE", "deg", "0.72", (0.50, 0.95)),
    ("STEP_P15_AID_MP", "%", "2.4", (1.0, 4.0)),
    ("STEP_P15_AID_SSE", "deg", "0.72", (0.50, 0.95)),
    ("STEP_P15_FF_RATE", "deg/s", "40", (36.0, 44.0)),
    ("STEP_P15_FF_TS", "s", "0.403", (0.36, 0.45)),
    ("STEP_P15_FF_TP", "s", "0.464", (0.42, 0.51)),
    ("STEP_P15_FF_MP", "%", "1.6", (0.5, 3.0)),
    ("STEP_P15_FF_SSE", "deg", "0.31", (0.20, 0.45)),
    ("STEP_P15_FF_LOAD", "lbf", "2728", (2200.0, 3300.0)),
    ("FR_BW", "Hz", "7.3", (6.5, 8.1)),
    ("FR_GM", "dB", "14.34", (12.0, 17.0)),
    ("FR_PM", "deg", "103.9", (90.0, 120.0)),
    ("EHSV_RES", "Hz", "70 .. 80", (65.0, 85.0)),
    ("EHSV_WHP", "Hz", "79.8", (79.5, 80.1)),
    ("SURF_RES", "Hz", "~55", (52.0, 59.0)),
    ("SURF_FN", "Hz", "56.27", (56.0, 56.5)),
    ("OMF1_FR1", "lbf", "~5300", (4700.0, 5800.0)),
    ("OMF1_FR2", "lbf", "~5300", (4700.0, 5800.0)),
    ("OMF1_SURF", "deg", "~1.4", (1.1, 1.7)),
    ("OMF50_FR1", "lbf", "~1500", (1100.0, 1900.0)),
    ("OMF50_FR2", "lbf", "~250", (100.0, 450.0)),
    ("OMF50_SURF", "deg", "~0.23", (0.15, 0.32)),
    ("OMF100_XP1", "in", "~0.001", (0.0005, 0.002)),
    ("OMF100_LOAD", "-", "~0 (inside backlash)", (0.0, 0.05)),
    ("OMF_CUTOFF", "Hz", "~80", (70.0, 95.0)),
    ("FAT_LUG_LO_START", "Hz", "0.3", (0.2, 0.45)),
    ("FAT_LUG_LO_END", "Hz", "~13", (10.0, 16.0)),
    ("FAT_LUG_HI_START", "Hz", "~53", (50.0, 56.0)),
    ("FAT_LUG_HI_END", "Hz", "~62", (59.0, 66.0)),
    ("FAT_ROD_MAX", "-", "< 1 everywhere", (0.0, 1.0)),
]
# Rows the model does not reach, with the reason (docs/validation.md). Never re-banded.
KNOWN_MISSES = {
    "STEP_P15_FF_TP": "prediction, not fitted: with the ff_gen tolerances the peak comes ~0.06 s later than the "
                      "thesis's; the model is better damped after the rate-limited ramp, and no free choice moves "
                      "it (docs/validation.md)",
    "FAT_LUG_LO_END": "prediction: the model's force-fight load falls off faster between 5 and 15 Hz than the "
                      "thesis's (1460 lbf at 13 Hz where the thesis's band edge implies ~2100 lbf), so the first "
                      "lug band ends at ~8 Hz; with Ka rigid instead of in series it ends at 11.8 Hz but "
                      "STEP_P15_FF_LOAD leaves its band (docs/validation.md)",
    "FAT_LUG_HI_END": "prediction: the coupled surface/actuator resonance sits ~2 Hz below the thesis's, so the "
                      "second lug band (51.6 .. 58.3 Hz) ends before 59 Hz; Ka in series lowers that mode "
                      "(rigid: 49.7 .. 61.9 Hz) (docs/validation.md)",
}
FITTED_ROWS = {"STEP_P15_TR", "STEP_P15_TD", "STEP_P15_MP", "STEP_M25_TR", "STEP_M25_TD", "FR_BW", "FR_GM", "FR_PM"}

HALF_MAX_HINGE_MOMENT_INLBF = 0.5 * 23200.0  # 50 % of Ap*2900 psid*4 in (4.1.1)
FR_FREQS_HZ = np.array([0.1, 0.3, 0.5, 0.7, 0.9] + list(range(1, 31)) + list(range(31, 60, 2))
                       + list(range(60, 101, 2)), float)
FR_AMPLITUDE_DEG = 0.5
STEP_DURATION_S = 1.5
SURFACE_RIG_DAMPING = 300.0  # "structural damping was reduced" (4.2): 10 % of Bstr, zeta ~0.05
EHSV_FREQS_HZ = np.arange(5.0, 150.01, 1.0)
SURF_FREQS_HZ = np.arange(20.0, 100.01, 0.5)
STEP_DECIMATION = 10  # 1e-4 s samples


def model_variants(base_name: str, overrides: dict | None = None) -> dict[str, PlantParameters]:
    base = thesis_nominal() if base_name == "nominal" else thesis_force_fight()
    if overrides:
        base.update(overrides)
    cal = calibrated(base)
    if overrides:
        cal.update({k: v for k, v in overrides.items() if k in ("pid_form", "pid_output_gain")})
    return {"literal": PlantParameters(base), "calibrated": PlantParameters(cal)}


# ------------------------------------------------------------------ experiments
def run_step(params: PlantParameters, command_deg: float, hinge_moment_inlbf: float = 0.0):
    res = simulate(params, command_deg, hinge_moment_inlbf, STEP_DURATION_S, decimation=STEP_DECIMATION)
    m = measurements.step_metrics(res["time_s"], res["surface_deg"], command_deg)
    m["force_fight_lbf"] = abs(float(res["force_fight_lbf"][-1]))
    return m, res


def closed_loop_point(params: PlantParameters, freq_hz: float, amplitude_deg: float = FR_AMPLITUDE_DEG):
    """Surface / command at one frequency: 0.5 deg sine, no load (Run_FreqRes.m). Complex gain."""
    t_from = math.ceil(1.0 * freq_hz) / freq_hz  # >= 1 s of transient, whole periods
    periods = max(1, int(math.ceil(0.25 * freq_hz)))
    duration = t_from + periods / freq_hz
    w = 2 * math.pi * freq_hz
    res = simulate(params, lambda t: amplitude_deg * np.sin(w * t), 0.0, duration, decimation=10)
    t = res["time_s"]
    sel = t >= t_from - 1e-12
    tt = t[sel]
    y = res["surface_deg"][sel]
    yc = measurements.fourier_coefficient(tt, y, freq_hz)
    uc = measurements.fourier_coefficient(tt, amplitude_deg * np.sin(w * tt), freq_hz)
    return yc / uc


def _fr_task(args):
    values, f = args
    return closed_loop_point(PlantParameters(values), f)


def closed_loop_response(variants: dict[str, PlantParameters], freqs=FR_FREQS_HZ, jobs: int | None = None):
    tasks = [(name, f) for name in variants for f in freqs]
    payload = [(variants[name].values, f) for name, f in tasks]
    jobs = jobs or os.cpu_count() or 1
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            out = list(ex.map(_fr_task, payload, chunksize=4))
    else:
        out = [_fr_task(a) for a in payload]
    result = {}
    for name in variants:
        h = np.array([o for (n, _f), o in zip(tasks, out) if n == name])
        gain = 20 * np.log10(np.abs(h))
        phase = np.degrees(np.unwrap(np.angle(h)))
        result[name] = {"freq_hz": np.asarray(freqs), "gain_db": gain, "phase_deg": phase,
                        **measurements.closed_loop_margins(freqs, gain, phase)}
    return result


# ------------------------------------------------------------------ report
def compute_rows(jobs: int | None = None, keep_traces: bool = False, overrides: dict | None = None,
                 progress: bool = False):
    """All rows, for the literal and the calibrated model. ``overrides`` (e.g. {"substep_s": 5e-6})
    apply to every model of the report (the convergence check uses it)."""
    t0 = time.perf_counter()
    overrides = dict(overrides or {})
    nominal = model_variants("nominal", overrides)
    ff = model_variants("force_fight", overrides)
    values: dict[str, dict[str, float]] = {"literal": {}, "calibrated": {}}
    traces: dict[str, object] = {}
    for name in ("literal", "calibrated"):
        v = values[name]
        m, r = run_step(nominal[name], 15.0)
        traces[f"step_p15_{name}"] = r
        v.update(STEP_P15_TR=m["tr_s"], STEP_P15_TD=m["td_s"], STEP_P15_MP=m["mp_pct"])
        m, r = run_step(nominal[name], -25.0)
        traces[f"step_m25_{name}"] = r
        v.update(STEP_M25_TR=m["tr_s"], STEP_M25_TD=m["td_s"])
        # opposing: HM < 0 resists a +15 deg (trailing edge down) command in eq 3.36's sign
        m, r = run_step(nominal[name], 15.0, -HALF_MAX_HINGE_MOMENT_INLBF)
        traces[f"step_opp_{name}"] = r
        v.update(STEP_P15_OPP_RATE=m["rate_deg_s"], STEP_P15_OPP_TD=m["td_s"], STEP_P15_OPP_MP=m["mp_pct"],
                 STEP_P15_OPP_SSE=m["sse_deg"])
        m, r = run_step(nominal[name], 15.0, +HALF_MAX_HINGE_MOMENT_INLBF)
        traces[f"step_aid_{name}"] = r
        v.update(STEP_P15_AID_MP=m["mp_pct"], STEP_P15_AID_SSE=m["sse_deg"])
        m, r = run_step(ff[name], 15.0)
        traces[f"step_ff_{name}"] = r
        v.update(STEP_P15_FF_RATE=m["rate_deg_s"], STEP_P15_FF_TS=m["ts_s"], STEP_P15_FF_TP=m["tp_s"],
                 STEP_P15_FF_MP=m["mp_pct"], STEP_P15_FF_SSE=m["sse_deg"], STEP_P15_FF_LOAD=m["force_fight_lbf"])
    fr_variants = model_variants("nominal", {**overrides, "backlash_rad": (0.0, 0.0)})  # Run_FreqRes: no backlash
    fr = closed_loop_response(fr_variants, jobs=jobs)
    traces["fr"] = fr
    for name in ("literal", "calibrated"):
        values[name].update(FR_BW=fr[name]["bw_hz"], FR_GM=fr[name]["gm_db"], FR_PM=fr[name]["pm_deg"])
    # block rigs and formulas do not depend on the loop calibration
    p = nominal["literal"]
    rig_dt = 1e-5 * p.values["substep_s"] / thesis_nominal()["substep_s"]  # RK4 rigs follow the step
    mag, ph = ehsv_frequency_response(p, EHSV_FREQS_HZ, dt=rig_dt)
    traces["ehsv"] = (EHSV_FREQS_HZ, mag, ph)
    smag, sph = surface_frequency_response(p, SURF_FREQS_HZ, damping_inlbf_s_per_rad=SURFACE_RIG_DAMPING, dt=rig_dt)
    traces["surface"] = (SURF_FREQS_HZ, smag, sph)
    pv = p.values
    block = {
        "EHSV_RES": measurements.resonance_peak_hz(EHSV_FREQS_HZ, mag),
        "EHSV_WHP": p.whp_hz,
        "SURF_RES": measurements.resonance_peak_hz(SURF_FREQS_HZ, smag),
        "SURF_FN": natural_frequency_hz(pv["surface_stiffness_inlbf_per_rad"], pv["lug_stiffness_inlbf_per_rad"][0],
                                        pv["lug_stiffness_inlbf_per_rad"][1], pv["surface_inertia_inlbf_s2_per_rad"]),
    }
    for name in values:
        values[name].update(block)
    # OMF sweep (Run_EF.m): electrical OMF on actuator 1, 100 mA square through the 8 mA limit
    for name in ("literal", "calibrated"):
        sweep = run_sweep(nominal[name].values, jobs=jobs, progress=progress, label=f"OMF sweep ({name})")
        rows = omf_rows(sweep)
        traces[f"omf_sweep_{name}"] = (sweep, rows)
        values[name].update({k: v for k, v in rows.items() if not k.startswith("_")})
    if keep_traces:
        for f in (1.0, 50.0, 100.0):
            traces[f"omf_trace_{f:g}"] = sweep_point(nominal["calibrated"].values, f, keep_trace=True)["trace"]
    records = []
    for rid, unit, thesis, band in ROWS:
        val = float(values["calibrated"][rid])
        lit = float(values["literal"][rid])
        ok = bool(math.isfinite(val) and band[0] <= val <= band[1])
        rec = {"id": rid, "value": val, "unit": unit, "thesis": thesis, "band": list(band), "pass": ok,
               "literal_value": lit, "literal_pass": bool(math.isfinite(lit) and band[0] <= lit <= band[1]),
               "fitted": rid in FITTED_ROWS}
        if not ok and rid in KNOWN_MISSES:
            rec["reason"] = KNOWN_MISSES[rid]
        records.append(rec)
    elapsed = time.perf_counter() - t0
    return (records, elapsed, traces) if keep_traces else (records, elapsed)


def format_table(records) -> str:
    lines = [f"{'id':<20} {'unit':<6} {'thesis':<22} {'band':<16} {'literal':>10} {'calibrated':>11}  pass",
             "-" * 96]
    for r in records:
        band = f"{r['band'][0]:g} .. {r['band'][1]:g}"
        mark = "ok" if r["pass"] else "FAIL"
        fit = " (fitted)" if r.get("fitted") else ""
        lines.append(f"{r['id']:<20} {r['unit']:<6} {r['thesis']:<22} {band:<16} {r['literal_value']:>10.4g} "
                     f"{r['value']:>11.4g}  {mark}{fit}")
    n_ok = sum(r["pass"] for r in records)
    for r in records:
        if not r["pass"]:
            lines.append(f"{r['id']}: {r.get('reason', 'not in band (no documented reason yet)')}")
    lines.append("-" * 96)
    lines.append(f"{n_ok}/{len(records)} rows in band (calibrated); "
                 f"{sum(r['literal_pass'] for r in records)}/{len(records)} with the literal parameters")
    return "\n".join(lines)


def convergence(jobs: int | None = None, factor: float = 0.5) -> int:
    """Halve the sub-step and report how far every row moves (docs/validation.md, Numerics)."""
    base, t_base = compute_rows(jobs=jobs)
    dt = PlantParameters().values["substep_s"]
    fine, t_fine = compute_rows(jobs=jobs, overrides={"substep_s": dt * factor})
    worst = 0.0
    print(f"{'id':<20} {'dt=' + format(dt, 'g'):>12} {'dt=' + format(dt * factor, 'g'):>12} {'change %':>9}")
    for a, b in zip(base, fine):
        for key in ("value", "literal_value"):
            va, vb = a[key], b[key]
            if math.isfinite(va) and math.isfinite(vb):
                rel = abs(vb - va) / max(abs(va), 1e-12) * 100
            else:
                rel = 0.0 if (math.isnan(va) and math.isnan(vb)) else math.inf
            if key == "value":
                print(f"{a['id']:<20} {va:12.5g} {vb:12.5g} {rel:9.3f}")
            if abs(va) > 1e-3 or abs(vb) > 1e-3:  # relative change of near-zero rows (Mp ~ 1e-5 %) is meaningless
                worst = max(worst, rel)
    print(f"largest change over all rows (calibrated and literal): {worst:.3f} %  "
          f"({t_base:.0f} s and {t_fine:.0f} s)")
    return 0 if worst <= 1.0 else 1


def main(json_path: str | None = None, plots_dir: str | None = None, jobs: int | None = None,
         force: bool = False) -> int:
    if json_path:
        check_output_path(json_path, force, "--json")
    if plots_dir:
        check_output_dir(plots_dir, "--plots")
    records, elapsed, traces = compute_rows(jobs=jobs, keep_traces=True, progress=sys.stderr.isatty())
    print(format_table(records))
    print(f"validation computed in {elapsed:.1f} s")
    if json_path:
        atomic_write_json(json_path, records)
        print(f"wrote {json_path}")
    if plots_dir:
        from .plots import omf_plots, validation_plots
        files = validation_plots(traces, records, plots_dir) + omf_plots(traces, records, plots_dir)
        print(f"wrote {len(files)} figures to {plots_dir}")
    return 0
