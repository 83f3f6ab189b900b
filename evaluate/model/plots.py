"""Figures of the validation report, numbered as in the thesis (chapter 4), thesis values marked."""
from __future__ import annotations

import os

import numpy as np

from hydro_env import simulate

from .omf_sweeps import allowable_stresses


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(plt, fig, path: str, dpi: int = 110) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def _thesis(records, rid):
    for r in records:
        if r["id"] == rid:
            return r
    raise KeyError(rid)


def _step_figure(plt, traces, key, title, command, marks, path):
    fig, ax = plt.subplots(figsize=(7, 4.2))
    cal = traces[f"{key}_calibrated"]
    lit = traces[f"{key}_literal"]
    ax.plot(cal["time_s"], cal["command_deg"], color="0.6", lw=1, label="rate-limited command")
    ax.plot(cal["time_s"], cal["surface_deg"], lw=1.8, label="surface (calibrated)")
    ax.plot(lit["time_s"], lit["surface_deg"], lw=1.2, ls="--", label="surface (literal parameters)")
    for label, t_thesis in marks:
        ax.axvline(t_thesis, color="k", ls=":", lw=1)
        ax.text(t_thesis, 0.05 * command, f" thesis {label} = {t_thesis:.3f} s", rotation=90, va="bottom", fontsize=8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("surface angle (deg, + = trailing edge down)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    return _save(plt, fig, path)


def validation_plots(traces, records, outdir: str) -> list[str]:
    plt = _plt()
    os.makedirs(outdir, exist_ok=True)
    files = []
    files.append(_step_figure(plt, traces, "step_p15", "Fig 4-2: step 0 -> +15 deg", 15.0,
                              [("Td", 0.221)],
                              os.path.join(outdir, "fig_4_2_step_p15.png")))
    files.append(_step_figure(plt, traces, "step_m25", "Fig 4-3: step 0 -> -25 deg", -25.0, [("Td", 0.348)],
                              os.path.join(outdir, "fig_4_3_step_m25.png")))
    files.append(_step_figure(plt, traces, "step_opp", "Fig 4-5: +15 deg, opposing HM = 50 % (thesis sse 0.72 deg)",
                              15.0, [("Td", 0.248)], os.path.join(outdir, "fig_4_5_step_opposing.png")))
    files.append(_step_figure(plt, traces, "step_aid", "Fig 4-8: +15 deg, aiding HM = 50 % (thesis Mp 2.4 %)",
                              15.0, [], os.path.join(outdir, "fig_4_8_step_aiding.png")))
    files.append(_step_figure(plt, traces, "step_ff", "Fig 4-9: +15 deg with the ff_gen tolerances "
                              "(thesis Ts 0.403, Tp 0.464 s)", 15.0, [("Ts", 0.403), ("Tp", 0.464)],
                              os.path.join(outdir, "fig_4_9_step_ff.png")))
    # Fig 4-10: structure loads of the force-fight step
    fig, ax = plt.subplots(figsize=(7, 4.2))
    r = traces["step_ff_calibrated"]
    ax.plot(r["time_s"], r["load_lbf_1"], label="Fr1")
    ax.plot(r["time_s"], r["load_lbf_2"], label="Fr2")
    ax.plot(r["time_s"], r["force_fight_lbf"], label="FF = Fr1 - Fr2", lw=1.8)
    ax.axhline(2728, color="k", ls=":", lw=1)
    ax.axhline(-2728, color="k", ls=":", lw=1)
    ax.text(0.02, 2728, " thesis |FF| = 2728 lbf", va="bottom", fontsize=8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("load (lbf)")
    ax.set_title("Fig 4-10: structure loads, step with force-fight (calibrated)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    files.append(_save(plt, fig, os.path.join(outdir, "fig_4_10_ff_loads.png"), 110))
    # Fig 4-11: closed-loop frequency response
    fr = traces["fr"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, ls in (("calibrated", "-"), ("literal", "--")):
        a1.semilogx(fr[name]["freq_hz"], fr[name]["gain_db"], ls=ls, label=name)
        a2.semilogx(fr[name]["freq_hz"], fr[name]["phase_deg"], ls=ls, label=name)
    a1.axhline(-3, color="0.5", lw=0.8)
    a1.axvline(7.3, color="k", ls=":", lw=1)
    a1.text(7.3, -30, " thesis -3 dB at 7.3 Hz", fontsize=8)
    a1.axhline(-14.34, color="k", ls=":", lw=1)
    a1.text(0.12, -14.34, "thesis GM 14.34 dB", va="bottom", fontsize=8)
    a2.axhline(-180, color="0.5", lw=0.8)
    a2.axhline(-180 + 103.9, color="k", ls=":", lw=1)
    a2.text(0.12, -180 + 103.9, "thesis PM 103.9 deg", va="bottom", fontsize=8)
    a1.set_ylabel("gain (dB)")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (Hz)")
    a1.set_ylim(-60, 6)
    a2.set_ylim(-540, 10)
    a1.legend(fontsize=8)
    a1.set_title("Fig 4-11: surface / command, 0.5 deg sine, no backlash, no load")
    for a in (a1, a2):
        a.grid(alpha=0.3, which="both")
    files.append(_save(plt, fig, os.path.join(outdir, "fig_4_11_frequency_response.png"), 110))
    # Fig 4-14 and 4-15: block rigs
    for key, fname, title, ylabel, mark, rid in (
            ("ehsv", "fig_4_14_ehsv.png", "Fig 4-14: EHSV spool position / current (+-1 mA)", "|xv / i| (in/mA)",
             79.8, "EHSV_RES"),
            ("surface", "fig_4_15_surface.png", "Fig 4-15: surface / ram (+-0.1 in on both rams, Bstr/10)",
             "|theta / xp| (rad/in)", 56.27, "SURF_RES")):
        f, mag, _ph = traces[key]
        fig, ax = plt.subplots(figsize=(7, 4.2))
        ax.semilogy(f, mag)
        ax.axvline(mark, color="k", ls=":", lw=1)
        ax.text(mark, mag.min(), f" thesis {mark} Hz", fontsize=8)
        peak = _thesis(records, rid)["value"]
        ax.axvline(peak, color="C3", ls="--", lw=1)
        ax.text(peak, mag.max(), f" model peak {peak:.1f} Hz", fontsize=8, va="top", ha="right", color="C3")
        if key == "ehsv":
            ax.axvspan(70, 80, color="0.85", zorder=0, label="thesis resonance 70-80 Hz")
            ax.legend(fontsize=8)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(alpha=0.3, which="both")
        files.append(_save(plt, fig, os.path.join(outdir, fname), 110))
    return files


def omf_plots(traces, records, outdir: str) -> list[str]:
    """Figs 4-17..4-26 (electrical OMF at 1, 50, 100 Hz and over the sweep), 4-28 and 4-31 (stress
    against the allowable at the rod and the lug)."""
    plt = _plt()
    os.makedirs(outdir, exist_ok=True)
    files = []
    for f, fig_loads, fig_surf, fr_t, fs_t in ((1.0, "4_17", "4_18", 5300, 1.4), (50.0, "4_19", "4_20", (1500, 250), 0.23),
                                                (100.0, "4_21", "4_22", 0, None)):
        r = traces[f"omf_trace_{f:g}"]
        t = r["time_s"]
        span = t >= t[-1] - max(3.0 / f, 0.06)
        fig, ax = plt.subplots(figsize=(7, 4.2))
        ax.plot(t[span], r["load_lbf_1"][span], label="Fr1 (failed actuator)")
        ax.plot(t[span], r["load_lbf_2"][span], label="Fr2 (good actuator)")
        for v in (fr_t if isinstance(fr_t, tuple) else (fr_t,)):
            if v:
                ax.axhline(v, color="k", ls=":", lw=1)
                ax.axhline(-v, color="k", ls=":", lw=1)
                ax.text(t[span][0], v, f" thesis ~{v} lbf", va="bottom", fontsize=8)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("load (lbf)")
        ax.set_title(f"Fig {fig_loads.replace('_', '-')}: structure loads, electrical OMF at {f:g} Hz (steady state)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        files.append(_save(plt, fig, os.path.join(outdir, f"fig_{fig_loads}_omf_loads_{f:g}hz.png"), 110))
        fig, ax = plt.subplots(figsize=(7, 4.2))
        ax.plot(t[span], r["surface_deg"][span])
        if fs_t:
            for v in (fs_t, -fs_t):
                ax.axhline(v, color="k", ls=":", lw=1)
            ax.text(t[span][0], fs_t, f" thesis +-{fs_t} deg", va="bottom", fontsize=8)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("surface angle (deg)")
        ax.set_title(f"Fig {fig_surf.replace('_', '-')}: surface travel, electrical OMF at {f:g} Hz")
        ax.grid(alpha=0.3)
        files.append(_save(plt, fig, os.path.join(outdir, f"fig_{fig_surf}_omf_surface_{f:g}hz.png"), 110))
    # Fig 4-23: ram 1 at 100 Hz against the backlash
    r = traces["omf_trace_100"]
    t = r["time_s"]
    span = t >= t[-1] - 0.05
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.plot(t[span], r["ram_position_in_1"][span] * 1e3)
    ax.axhline(1.0, color="k", ls=":", lw=1)
    ax.axhline(-1.0, color="k", ls=":", lw=1)
    ax.text(t[span][0], 1.0, " thesis +-0.001 in", va="bottom", fontsize=8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("ram 1 position (1e-3 in)")
    ax.set_title("Fig 4-23: ram of the failed actuator, electrical OMF at 100 Hz")
    ax.grid(alpha=0.3)
    files.append(_save(plt, fig, os.path.join(outdir, "fig_4_23_omf_ram_100hz.png"), 110))
    # Figs 4-24..4-26: the sweep
    sweep, rows = traces["omf_sweep_calibrated"]
    f = np.array([s["freq_hz"] for s in sweep])
    for fig_id, key, label in (("4_24", "fr1", "actuator 1 (failed)"), ("4_25", "fr2", "actuator 2 (good)")):
        fig, ax = plt.subplots(figsize=(7, 4.2))
        ax.semilogx(f, [s[f"{key}_max"] for s in sweep], label="max (tension)")
        ax.semilogx(f, [s[f"{key}_min"] for s in sweep], label="min (compression)")
        ax.axvline(_thesis(records, "OMF_CUTOFF")["value"], color="C3", ls="--", lw=1)
        ax.axvline(80, color="k", ls=":", lw=1)
        ax.text(80, 0, " thesis cut-off ~80 Hz", fontsize=8)
        ax.set_xlabel("OMF frequency (Hz)")
        ax.set_ylabel("steady peak load (lbf)")
        ax.set_title(f"Fig {fig_id.replace('_', '-')}: load on {label}, square-wave electrical OMF")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        files.append(_save(plt, fig, os.path.join(outdir, f"fig_{fig_id}_sweep_{key}.png"), 110))
    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.semilogx(f, [s["surface_travel_deg"] for s in sweep])
    ax.plot([1.0], [2.8], "k*", label="thesis 2.8 deg at 1 Hz")
    ax.set_xlabel("OMF frequency (Hz)")
    ax.set_ylabel("surface travel, peak to peak (deg)")
    ax.set_title("Fig 4-26: surface travel, square-wave electrical OMF")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    files.append(_save(plt, fig, os.path.join(outdir, "fig_4_26_sweep_surface.png"), 110))
    rod_allow, lug_allow = allowable_stresses(f)
    for fig_id, key, allow, ratio_key, thesis_txt in (
            ("4_28", "rod_stress_ksi", rod_allow, "_rod_ratio", "thesis: below the allowable everywhere"),
            ("4_31", "lug_stress_ksi", lug_allow, "_lug_ratio", "thesis bands 0.3-13 Hz and 53-62 Hz")):
        fig, ax = plt.subplots(figsize=(7, 4.2))
        stress = allow * rows[ratio_key]  # the compared (R-reduced for the lug) peak stress
        ax.loglog(f, stress, label="peak stress (model)")
        ax.loglog(f, allow, "k--", label="allowable: 10 % of life per 1-h flight, SF 4")
        if key == "lug_stress_ksi":
            for a, b in ((0.3, 13.0), (53.0, 62.0)):
                ax.axvspan(a, b, color="0.9", zorder=0)
            ax.text(0.12, allow.min(), thesis_txt, fontsize=8)
        else:
            ax.text(0.12, stress.max(), thesis_txt, fontsize=8, va="top")
        ax.set_ylim(0.1, 3 * max(allow.max(), np.nanmax(stress)))
        ax.set_xlabel("OMF frequency (Hz)")
        ax.set_ylabel("stress (ksi)")
        name = "piston rod (15-5PH H1025, R = -1)" if key == "rod_stress_ksi" else "fixture lug (7050-T74 Kt = 3 stand-in, R = 0)"
        ax.set_title(f"Fig {fig_id.replace('_', '-')}: {name}", fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        files.append(_save(plt, fig, os.path.join(outdir, f"fig_{fig_id}_stress_{key.split('_')[0]}.png"), 110))
    return files


def damped_force_velocity(params, outdir: str) -> str:
    """Force-velocity curve of a passivated (damped) actuator: lane 1 damped from t = 0, lane 2 drives
    the surface with ramps of 5 .. 40 deg/s; resisting force Ap*(P1 - P2) against ram velocity, with
    the orifice law of the damping orifice in parallel with the internal leakage (eq 3.9)."""
    import math

    plt = _plt()
    os.makedirs(outdir, exist_ok=True)
    v_meas, f_meas = [], []
    for rate in (2.5, 5.0, 10.0, 20.0, 30.0, 40.0):
        res = simulate(params, lambda t, r=rate: np.clip(r * (t - 0.2), 0.0, 12.0), 0.0, 0.2 + 12.0 / rate,
                       decimation=100, passivations={1: 0.0})
        t = res["time_s"]
        sel = (t > 0.2 + 0.3 * 12.0 / rate) & (t < 0.2 + 0.9 * 12.0 / rate)
        v = np.gradient(res["ram_position_in_1"], t)[sel]
        dp = (res["chamber1_pressure_psi_1"] - res["chamber2_pressure_psi_1"])[sel]
        v_meas.append(float(np.mean(-v)))
        f_meas.append(float(np.mean(dp)) * params.values["piston_area_in2"][0])
    g = params.values
    k = g["orifice_cd"] * math.sqrt(2 / 8.965e-5) * (g["damping_orifice_area_in2"] + g["internal_leak_area_in2"])
    ap = g["piston_area_in2"][0]
    vv = np.linspace(0, 1.1 * max(v_meas), 100)
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.plot(vv, ap * (ap * vv / k) ** 2, "k--", label="orifice law: F = Ap (Ap v / (Cd A sqrt(2/rho)))^2")
    ax.plot(v_meas, f_meas, "o", label="simulated (lane 2 drives, lane 1 damped)")
    ax.set_xlabel("ram velocity (in/s)")
    ax.set_ylabel("hydraulic resisting force Ap (P1 - P2) (lbf)")
    ax.set_title(f"Damped mode: orifice {g['damping_orifice_area_in2']} in2 (+ internal leakage)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(plt, fig, os.path.join(outdir, "fig_damped_force_velocity.png"), 100), list(zip(v_meas, f_meas))
