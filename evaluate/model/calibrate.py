"""Fit of the loop-speed calibration (``python -m evaluate calibrate``), rerunnable by anyone.

The printed parameters do not reproduce the thesis's loop speed (docs/references.md#pid). The
validation contract (docs/references.md#validation-contract) allows one reading of an ambiguous block
or one named factor, fitted on the nominal STEP_P15_*, STEP_M25_* and FR_* rows only. The objective,
fixed before the fit:

    J = sum over (STEP_P15_TR, STEP_P15_TD, STEP_M25_TR, STEP_M25_TD, FR_BW, FR_GM, FR_PM) of
        ((value - thesis) / half band width)^2,    subject to all eight fitted rows in their bands
        (STEP_P15_MP, "very low", enters as a constraint only),

scanned over both readings of the discrete PID (``pid_form``) and the factor ``pid_output_gain``:
a coarse grid (0.05) over 1.0 .. 2.2, then a fine one (0.01) around the best coarse point.
No other row enters the fit: loads, tolerances, OMF and fatigue rows stay predictions.
"""
from __future__ import annotations

import math
import time

import numpy as np

from hydro_env import PlantParameters, thesis_nominal

from .validate import FR_FREQS_HZ, ROWS, closed_loop_response, run_step
from ..outputs import atomic_write_json, check_output_path

TARGETS = {"STEP_P15_TR": 0.299, "STEP_P15_TD": 0.221, "STEP_M25_TR": 0.500, "STEP_M25_TD": 0.348,
           "FR_BW": 7.3, "FR_GM": 14.34, "FR_PM": 103.9}
BANDS = {rid: band for rid, _u, _t, band in ROWS}
CAL_FREQS_HZ = FR_FREQS_HZ[FR_FREQS_HZ <= 40.0]  # every margin crossing lies below 40 Hz


def objective(rows: dict[str, float]) -> float:
    """J, or inf when a fitted row is outside its band (or not finite)."""
    j = 0.0
    for rid in list(TARGETS) + ["STEP_P15_MP"]:
        lo, hi = BANDS[rid]
        v = rows[rid]
        if not (math.isfinite(v) and lo <= v <= hi):
            return math.inf
        if rid in TARGETS:
            j += ((v - TARGETS[rid]) / (0.5 * (hi - lo))) ** 2
    return j


def fitted_rows(form: str, gains, jobs: int | None = None) -> list[dict]:
    out = []
    variants = {}
    steps = {}
    for g in gains:
        v = thesis_nominal()
        v.update(pid_form=form, pid_output_gain=float(g))
        p = PlantParameters(v)
        a, _ = run_step(p, 15.0)
        b, _ = run_step(p, -25.0)
        steps[g] = {"STEP_P15_TR": a["tr_s"], "STEP_P15_TD": a["td_s"], "STEP_P15_MP": a["mp_pct"],
                    "STEP_M25_TR": b["tr_s"], "STEP_M25_TD": b["td_s"]}
        variants[str(g)] = PlantParameters(v, backlash_rad=(0.0, 0.0))
    fr = closed_loop_response(variants, freqs=CAL_FREQS_HZ, jobs=jobs)
    for g in gains:
        r = dict(steps[g])
        f = fr[str(g)]
        r.update(FR_BW=f["bw_hz"], FR_GM=f["gm_db"], FR_PM=f["pm_deg"])
        out.append({"pid_form": form, "pid_output_gain": float(g), "rows": r, "objective": objective(r)})
    return out


def main(json_path: str | None = None, jobs: int | None = None, force: bool = False) -> int:
    if json_path:
        check_output_path(json_path, force, "--json")
    t0 = time.perf_counter()
    results = []
    for form in ("per_sample", "simulink"):
        gains = np.round(np.arange(1.0, 2.201, 0.05), 3)
        results += fitted_rows(form, gains, jobs)
    coarse = min(results, key=lambda r: r["objective"])
    if math.isfinite(coarse["objective"]):
        g0 = coarse["pid_output_gain"]
        fine = [g for g in np.round(np.arange(g0 - 0.05, g0 + 0.0501, 0.01), 3) if abs(g - g0) > 1e-9]
        results += fitted_rows(coarse["pid_form"], fine, jobs)
    best = min(results, key=lambda r: r["objective"])
    print(f"{'pid_form':<11} {'gain':>5} {'J':>8}  " + " ".join(f"{k:>11}" for k in TARGETS))
    for r in results:
        print(f"{r['pid_form']:<11} {r['pid_output_gain']:5.2f} {r['objective']:8.3f}  "
              + " ".join(f"{r['rows'][k]:11.4g}" for k in TARGETS))
    print(f"best: pid_form={best['pid_form']!r}, pid_output_gain={best['pid_output_gain']:.2f}, "
          f"J={best['objective']:.3f}  ({time.perf_counter() - t0:.0f} s)")
    if json_path:
        atomic_write_json(json_path, {"best": best, "scan": results})
    return 0
