"""How visible an OMF is in what the flight-control computer sees, to an ideal observer.

Two questions a monitor answers, each asked of the signals themselves:

* **detection**: is there an OMF at all? The flight against its *healthy twin* (the same flight, the
  same rig, loads and seed, without the OMF), for every OMF kind;
* **isolation**: on which lane? For a liquid OMF, the flight against its *mirror*: the same signal with the opposite
  sign on the other lane (a liquid OMF adds s(t) to one lane's coil current, ``electrical_liquid``,
  or to its LVDT sample, ``lvdt_liquid``). For an LVDT OMF with a proportional loop and identical
  lanes the two settle alike (lane 1 reading x + e, or lane 2 reading x' - e, put the LVDT samples
  at c + e/2 and c - e/2 either way, c the command): the lane shows only through the loops' integral
  action, the lanes' differences (tolerances), friction, saturation and the dynamics.

Each pair is flown with the native batch, noise-free and otherwise identical; the observed features
differ by D(t). The scenario's sensor noise is white, Gaussian and independent per frame and channel
(hydro_env/observe.py); quantisation is taken as uniform noise of variance q^2 / 12. An observer that
knows everything but the question (the command, the hinge moment and gust, the rig's tolerances)
separates the two with

    d' = sqrt( sum over the frames from the onset to the deadline, over channels, of D^2 / sigma^2 )

the detection index of two known signals in white Gaussian noise; at equal priors its best error
rate is Phi(-d'/2). A real monitor knows neither the loads nor the tolerances, so d' is an upper
bound: a small d' says that no monitor can answer before the deadline; a large one says the answer
is in the signals, not that a monitor without the rig's data can find it. The deadline is the time
the flight (both actuators kept) spends its S-N budget, else the flight's end; ``window_s`` caps it.
The healthy twin's budget use at the deadline says how much of the flight's damage is the OMF's: a
twin that spends the budget as soon as the flight does marks a flight that is damaging without it.

``python -m evaluate observability --suite S --seeds A,B [--frequencies F1,F2] [--window-s W] --json FILE``
(docs/learned_monitors.md uses it on the OMFs the learned detectors miss).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from hydro_env.config import EnvConfig
from hydro_env.env_core import PlantBatch
from hydro_env.plant import layout as L
from hydro_env.scenarios import OMF, Scenario, SensorNoise

LIQUID_KINDS = ("electrical_liquid", "lvdt_liquid")
DECISION_FRAMES = 5  # frames per batch step (any value gives the same frames)
CHANNEL_GROUPS = {"lvdt_in": (L.F_LVDT, L.F_LVDT + 1), "delta_p_psi": (L.F_DELTA_P, L.F_DELTA_P + 1),
                  "current_cmd_ma": (L.F_CURRENT_CMD, L.F_CURRENT_CMD + 1)}


def mirror_omf(omf: OMF) -> OMF:
    """The same liquid OMF with the opposite sign on the other lane (phase + pi, kept within +-2 pi)."""
    if not isinstance(omf, OMF) or omf.kind not in LIQUID_KINDS:
        kind = getattr(omf, "kind", type(omf).__name__)
        raise ValueError(f"omf.kind: a mirror is defined for the liquid kinds {list(LIQUID_KINDS)}, got {kind!r}")
    phase = omf.phase_rad + math.pi
    if phase > 2 * math.pi:
        phase -= 2 * math.pi
    return dataclasses.replace(omf, lane=3 - omf.lane, phase_rad=phase)


def channel_sigmas(noise: SensorNoise) -> np.ndarray:
    """The standard deviation of each observed feature's noise (layout.F_*; 0 for the exact ones)."""
    sig = np.zeros(L.N_FEATURES)
    lvdt = math.sqrt(noise.lvdt_noise_in ** 2 + noise.lvdt_quantum_in ** 2 / 12.0)
    pressure = math.sqrt(noise.pressure_noise_psi ** 2 + noise.pressure_quantum_psi ** 2 / 12.0)
    for lane in range(2):
        sig[L.F_LVDT + lane] = lvdt
        sig[L.F_DELTA_P + lane] = math.sqrt(2.0) * pressure  # P1 - P2, each sensed
        sig[L.F_CURRENT_CMD + lane] = noise.current_noise_ma
    return sig


def fly_clean(scenarios: list[Scenario]) -> tuple[np.ndarray, np.ndarray, float]:
    """Each scenario flown noise-free with both actuators kept: (features (n, frames, 9), budget used
    after each frame (n, frames), the frame period in s). Frame j is at t = j * frame period."""
    quiet = [dataclasses.replace(s, noise=SensorNoise(0.0, 0.0, 0.0, 0.0, 0.0)) for s in scenarios]
    flown = PlantBatch(EnvConfig(decision_frames=DECISION_FRAMES, window_frames=DECISION_FRAMES), len(quiet)).fly_kept(quiet)
    feats, budget = flown.features, flown.budget_by_frame()
    if not np.isfinite(feats).all() or (flown.diverged_step >= 0).any():
        raise FloatingPointError("omf_observability: a flight diverged; no index is computed from it")
    return feats, budget, flown.frame_s


def d_prime(diff: np.ndarray, sig: np.ndarray) -> tuple[float, dict]:
    """d' of a feature difference (frames, 9) in noise ``sig`` (9,), and d'^2 by channel group
    (inf where a channel without noise differs at all)."""
    groups = {}
    for name, chans in CHANNEL_GROUPS.items():
        c = list(chans)
        s = sig[c]
        exact = s == 0
        if exact.any() and np.abs(diff[:, c][:, exact]).max(initial=0.0) > 0:
            groups[name] = math.inf
            continue
        groups[name] = float(((diff[:, c][:, ~exact] / s[~exact]) ** 2).sum())
    return math.sqrt(sum(groups.values())), groups


def observability(scenario: Scenario, window_s: float | None = None) -> dict:
    """Detection (against the healthy twin) and isolation (against the mirror) d' of ``scenario``'s
    liquid OMF over [onset, deadline] (module docstring), and the twin's budget use."""
    if not isinstance(scenario, Scenario) or scenario.omf is None:
        raise ValueError("scenario: a Scenario with an OMF is needed (scenario.omf is None)")
    if window_s is not None and not (isinstance(window_s, (int, float)) and math.isfinite(window_s) and window_s > 0):
        raise ValueError(f"window_s: a positive number of seconds or None, got {window_s!r}")
    liquid = scenario.omf.kind in LIQUID_KINDS
    twin = scenario.healthy_twin()
    flights = [scenario, twin] + ([dataclasses.replace(scenario, omf=mirror_omf(scenario.omf))] if liquid else [])
    feats, budget, frame_s = fly_clean(flights)
    n_frames = min(feats.shape[1], scenario.n_frames(frame_s))
    t = np.arange(n_frames) * frame_s
    spent = np.flatnonzero(budget[0, :n_frames] >= 1.0)
    spent_at = float(t[spent[0]]) if spent.size else None
    twin_spent = np.flatnonzero(budget[1, :n_frames] >= 1.0)
    onset = scenario.omf.onset_s
    deadline = spent_at if spent_at is not None else float(t[-1])
    if window_s is not None:
        deadline = min(deadline, onset + float(window_s))
    sel = (t >= onset) & (t <= deadline)
    sig = channel_sigmas(scenario.noise)
    ff = feats[:, :n_frames][:, sel]
    d_detect, by_detect = d_prime(ff[1] - ff[0], sig)
    d_lane, by_lane = d_prime(ff[2] - ff[0], sig) if liquid else (None, None)
    at_deadline = int(np.flatnonzero(t <= deadline)[-1])
    return {"seed": scenario.seed, "kind": scenario.omf.kind, "lane": scenario.omf.lane,
            "amplitude": scenario.omf.amplitude, "frequency_hz": scenario.omf.frequency_hz, "onset_s": onset,
            "budget_spent_at_s": spent_at, "deadline_s": deadline, "frames": int(sel.sum()),
            "d_prime_lane": d_lane, "d_prime_squared_lane_by_channel": by_lane,
            "wrong_lane_rate_ideal": None if d_lane is None else 0.5 * math.erfc(d_lane / (2.0 * math.sqrt(2.0))),
            "d_prime_detect": d_detect, "d_prime_squared_detect_by_channel": by_detect,
            "miss_rate_ideal": 0.5 * math.erfc(d_detect / (2.0 * math.sqrt(2.0))),
            "budget_used_at_deadline": float(budget[0, at_deadline]),
            "healthy_twin_budget_used_at_deadline": float(budget[1, at_deadline]),
            "healthy_twin_budget_used": float(budget[1, n_frames - 1]),
            "healthy_twin_budget_spent_at_s": float(t[twin_spent[0]]) if twin_spent.size else None}


def main(suite: str, seeds: list[int], frequencies_hz: list[float] | None = None, window_s: float | None = None,
         json_path: str | None = None, force: bool = False) -> int:
    """The indices of the named flights of ``suite`` (and of each at other OMF frequencies), printed
    and written as JSON."""
    from ..benchmark.suites import SUITES, suite_scenarios
    from ..outputs import atomic_write_json, check_output_path
    if json_path:
        check_output_path(json_path, force, "--json")
    if suite not in SUITES:
        raise ValueError(f"--suite: unknown suite {suite!r}; allowed: {list(SUITES)}")
    if not seeds:
        raise ValueError("--seeds: at least one flight seed of the suite is needed")
    if window_s is not None and not (math.isfinite(window_s) and window_s > 0):
        raise ValueError(f"--window-s: a positive number of seconds, got {window_s}")
    by_seed = {s.seed: s for s in suite_scenarios(suite)}
    flights = []
    for seed in seeds:
        sc = by_seed.get(seed)
        if sc is None:
            raise ValueError(f"--seeds: {seed} is not a flight of {suite!r}")
        if sc.omf is None:
            raise ValueError(f"--seeds: flight {seed} of {suite!r} is healthy; an OMF flight is needed")
        flights.append(sc)
        for f in frequencies_hz or []:
            if f != sc.omf.frequency_hz:
                flights.append(dataclasses.replace(sc, omf=dataclasses.replace(sc.omf, frequency_hz=float(f))))
    rows = []
    for v in flights:  # every variant checked (OMF construction) before the first flies
        row = {"suite": suite, "as_flown": v.omf.frequency_hz == by_seed[v.seed].omf.frequency_hz,
               **observability(v, window_s)}
        rows.append(row)
        print(f"{suite} seed {row['seed']} {row['kind']} lane {row['lane']} {row['amplitude']:.4g} "
              f"@ {row['frequency_hz']:.3g} Hz, onset {row['onset_s']:.2f} s, deadline {row['deadline_s']:.2f} s: "
              f"d' detect {row['d_prime_detect']:.1f}, lane "
              f"{'-' if row['d_prime_lane'] is None else format(row['d_prime_lane'], '.1f')}; budget used "
              f"{row['budget_used_at_deadline']:.2f} (healthy twin {row['healthy_twin_budget_used_at_deadline']:.2f})",
              flush=True)
    if json_path:
        atomic_write_json(json_path, {"suite": suite, "window_s": window_s, "rows": rows})
    return 0
