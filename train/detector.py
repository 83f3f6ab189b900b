"""Learned OMF detectors from labelled flights: data, network, training, export.

``python -m train --algo supervised`` (labels from the simulator's truth), ``--algo bc --teacher
NAME`` (behaviour cloning of a monitor) and ``--algo dagger --teacher NAME`` (the learner flies, the
teacher labels what the learner visits). docs/learned_monitors.md describes the data, the labels, the
network and the decision rule; ``monitors/learned.py`` is the numpy side that scores it.

Data. Flights are flown in the native batch (``hydro_env.env_core.PlantBatch``, every plant kept
active: a *keep-flight*), and every computer frame of what the computer sees is recorded with its
labels: whether an OMF is active, its lane and kind, the budget used so far and whether the flight
spends its budget if left alone (damaging). A training example is the window of the last
``window_frames`` frames ending at a decision step, its label the class the monitor should pick
there: 0 keep, or the failed lane once the OMF is active. Lane-mirror augmentation swaps the lanes'
channels and classes 1 and 2.
"""
from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass

import numpy as np

from evaluate.benchmark.scoring import leaderboard_row
from evaluate.benchmark.stress import STRESS_FAMILIES, WIDE_FAMILIES, family_generator
from evaluate.outputs import atomic_write_json
from hydro_env.env import OBS_LIMIT
from hydro_env.config import EnvConfig
from hydro_env.env_core import FEATURE_SCALE, PlantBatch
from hydro_env.outcome import flight_outcome
from hydro_env.scenarios import OMF_KINDS, Scenario, ScenarioGenerator
from monitors.learned import (CLIP, DEFAULT_CHANNEL_SET, CNNWeights, DecisionRule, DetectorNets, arch_channels,
                              first_action, input_channels, mirror_channels, n_channels)

DECISION_FRAMES = 10
FRAME_S = 0.002
KIND_CODE = {None: 0, **{k: i + 1 for i, k in enumerate(OMF_KINDS)}}
KIND_NAME = {v: k for k, v in KIND_CODE.items()}


# ------------------------------------------------------------------ flights
@dataclass
class Flights:
    """Recorded keep-flights: ``frames[f, j]`` the 9 physical features of frame j of flight f."""

    frames: np.ndarray  # (F, J, 9) float32, physical units (monitors.base.frames)
    n_frames: np.ndarray  # (F,) frames recorded per flight
    lane: np.ndarray  # (F,) 0 healthy, 1 or 2
    kind: np.ndarray  # (F,) KIND_CODE
    onset_s: np.ndarray  # (F,) inf for healthy flights
    amplitude: np.ndarray  # (F,)
    frequency_hz: np.ndarray  # (F,)
    budget: np.ndarray  # (F, steps + 1) budget used after each decision step (step 0: after reset)
    damaging: np.ndarray  # (F,) bool: the keep-flight spends its budget
    seeds: np.ndarray  # (F,)
    family: np.ndarray  # (F,) str

    def __len__(self):
        return len(self.lane)

    @staticmethod
    def concat(parts: list["Flights"]) -> "Flights":
        j = max(p.frames.shape[1] for p in parts)
        s = max(p.budget.shape[1] for p in parts)

        def pad(a, n, axis=1):
            w = [(0, 0)] * a.ndim
            w[axis] = (0, n - a.shape[axis])
            return np.pad(a, w, mode="edge") if a.shape[axis] else a

        return Flights(np.concatenate([pad(p.frames, j) for p in parts]),
                       *[np.concatenate([getattr(p, f.name) for p in parts])
                         for f in dataclasses.fields(Flights)[1:7]],
                       np.concatenate([pad(p.budget, s) for p in parts]),
                       *[np.concatenate([getattr(p, f.name) for p in parts])
                         for f in dataclasses.fields(Flights)[8:]])

    def save(self, path: str) -> None:
        tmp = path + ".tmp.npz"
        np.savez(tmp, **{f.name: getattr(self, f.name) for f in dataclasses.fields(self)})
        os.replace(tmp, path)

    @staticmethod
    def load(path: str) -> "Flights":
        with np.load(path, allow_pickle=False) as z:
            return Flights(**{f.name: z[f.name] for f in dataclasses.fields(Flights)})


def _as_seen(feats: np.ndarray) -> np.ndarray:
    """Physical features as a monitor recovers them from the env's float32 observation
    (scaled, clipped to +-OBS_LIMIT, cast, scaled back: ``monitors.base.frames``)."""
    obs = np.clip(feats / FEATURE_SCALE, -OBS_LIMIT, OBS_LIMIT).astype(np.float32)
    return obs.astype(np.float64) * FEATURE_SCALE


def fly_keep(scenarios: list[Scenario], family: str = "", batch_size: int = 64, progress=None) -> Flights:
    """Every scenario flown to its end with both actuators kept, in batches of ``batch_size``
    plants of the native batch; the observed frames and labels (see the module docstring)."""
    config = EnvConfig(decision_frames=DECISION_FRAMES, window_frames=DECISION_FRAMES)
    parts = []
    for b0 in range(0, len(scenarios), batch_size):
        chunk = scenarios[b0:b0 + batch_size]
        n = len(chunk)
        flown = PlantBatch(config, n, parallel=n > 1).fly_kept(chunk)
        fr = _as_seen(flown.features).astype(np.float32)
        budget, n_frames, diverged_at = flown.budget_used, flown.n_frames, flown.diverged_step
        if (diverged_at >= 0).any():  # never trained on: a flight that diverged is dropped, and said so
            bad = np.flatnonzero(diverged_at >= 0)
            print(f"  fly_keep: {bad.size} of {n} flights diverged (seeds "
                  f"{[chunk[i].seed for i in bad][:5]}); dropped", flush=True)
            keep = np.flatnonzero(diverged_at < 0)
            fr, budget, n_frames = fr[keep], budget[keep], n_frames[keep]
            chunk = [chunk[i] for i in keep]
            n = len(chunk)
            if n == 0:
                continue
        omf = [sc.omf for sc in chunk]
        parts.append(Flights(
            fr, np.minimum(n_frames, fr.shape[1]), np.array([0 if o is None else int(o.lane) for o in omf]),
            np.array([KIND_CODE[None if o is None else o.kind] for o in omf]),
            np.array([math.inf if o is None else float(o.onset_s) for o in omf]),
            np.array([0.0 if o is None else float(o.amplitude) for o in omf]),
            np.array([0.0 if o is None else float(o.frequency_hz) for o in omf]),
            budget, np.array([o is not None for o in omf]) & (budget.max(axis=1) >= 1.0),
            np.array([sc.seed for sc in chunk], dtype=np.int64), np.array([family] * n)))
        if progress:
            progress(b0 + n, len(scenarios))
    return Flights.concat(parts)


# ------------------------------------------------------------------ training data
# the training mixtures: (family, generator, flights). "standard": the stress families' settings with
# seeds of their own ("train/<family>/i") beside the default generator, so the data covers the
# envelope; "wide": the standard mixture plus the wide families of evaluate.benchmark.stress, which go
# past the stress design to the generator's limits (rate, load, noise, OMFs in the worst corner)
TRAINING_MIXTURES = ("standard", "wide")


def training_mixture(scale: float = 1.0, mixture: str = "standard") -> list[tuple[str, ScenarioGenerator, int]]:
    if mixture not in TRAINING_MIXTURES:
        raise ValueError(f"--mixture: {mixture!r} is not a training mixture; allowed: {list(TRAINING_MIXTURES)}")
    mix = [("default", ScenarioGenerator(), 1200), ("default_omf", ScenarioGenerator(healthy_fraction=0.2), 400)]
    for fam, (_s, healthy, _n) in STRESS_FAMILIES.items():
        mix.append((fam, family_generator(fam), 300 if healthy > 0 else 150))
    if mixture == "wide":
        mix.extend((fam, family_generator(fam), n) for fam, (_s, _h, n) in WIDE_FAMILIES.items())
    return [(name, gen, max(1, int(round(scale * n)))) for name, gen, n in mix]


def collect_training_flights(scale: float = 1.0, seed_name: str = "train", log=print, mixture: str = "standard",
                             skip: tuple[str, ...] = ()) -> Flights:
    """Keep-flights of every family of the mixture (but those in ``skip``), family after family."""
    parts = []
    for name, gen, n in training_mixture(scale, mixture):
        if name in skip:
            continue
        t0 = time.perf_counter()
        parts.append(fly_keep(gen.suite(f"{seed_name}/{name}", n), family=name))
        log(f"  flew {n:5d} {name} keep-flights in {time.perf_counter() - t0:6.1f} s")
    return Flights.concat(parts)


def truth_label(t_act, onset_s, lane):
    """The class an action latched at ``t_act`` should be (arrays broadcast): the failed ``lane``
    once the passivation would be latched at >= onset + 1 frame (a detection, never early), else 0
    (keep; ``lane`` 0 on a healthy flight)."""
    return np.where(t_act >= onset_s + FRAME_S, lane, 0).astype(np.int64)


def step_labels(fl: Flights) -> tuple[np.ndarray, np.ndarray]:
    """(F, steps) window end frame of each decision step and its class label (0 keep, else the lane;
    -1 unused): the OMF is active when the passivation that step would command is latched at a time
    >= onset + 1 frame (so it counts as detected, never early)."""
    steps = fl.budget.shape[1] - 1
    end = 1 + DECISION_FRAMES * np.arange(1, steps + 1)  # frames seen after step k (exclusive end)
    t_act = end * FRAME_S  # the time at which an action chosen on this window is latched
    y = truth_label(t_act[None, :], fl.onset_s[:, None], fl.lane[:, None])
    y[decision_steps(fl)[:, None] <= np.arange(steps)[None, :]] = -1  # past a flight's own end: unused
    return np.broadcast_to(end, y.shape), y


def decision_steps(fl: Flights) -> np.ndarray:
    """(F,) decision steps a monitor acts on in each flight: the env ends a flight of n frames after
    ceil((n - 1) / 10) steps, and the observation that comes with the end is never acted on."""
    return np.ceil((fl.n_frames - 1) / DECISION_FRAMES).astype(np.int64) - 1


def windows(fl: Flights, idx_f: np.ndarray, end: np.ndarray, window_frames: int) -> np.ndarray:
    """(B, window_frames, 9) physical windows ending (exclusive) at frame ``end`` of flight ``idx_f``,
    frames before the first clamped to frame 0 (as the env starts its window)."""
    j = end[:, None] - window_frames + np.arange(window_frames)[None, :]
    return fl.frames[idx_f[:, None], np.maximum(j, 0)]


# ------------------------------------------------------------------ the network
STRIDES, KERNEL = (2, 2, 2, 2, 1), 5  # the convolutions' strides and kernel (frames)
def build_network(window_frames: int, channels=(24, 32, 48, 48, 64), strides=STRIDES, k: int = KERNEL,
                  hidden: int = 64, channel_set: str = DEFAULT_CHANNEL_SET):
    import torch
    from torch import nn
    n_in = n_channels(channel_set)
    t = int(window_frames)
    for s in strides:
        t = (t - k) // s + 1
    if t < 1:
        raise ValueError(f"window_frames = {window_frames} is too short for {len(strides)} convolutions of kernel {k} "
                         f"and strides {tuple(strides)}; allowed: >= {min_window_frames(strides, k)}")

    class TemporalCNN(nn.Module):
        def __init__(self):
            super().__init__()
            layers, c_in = [], n_in
            for j, (c, s) in enumerate(zip(channels, strides)):
                layers.append(nn.Conv1d(c_in, c, k, stride=s))
                c_in = c
            self.convs = nn.ModuleList(layers)
            self.hidden = nn.Linear(3 * c_in, hidden)
            self.out = nn.Linear(hidden, 3)

        def features(self, x):
            """The hidden layer: the convolutions, pooled (mean, max, last), through ``hidden``."""
            for conv in self.convs:
                x = torch.relu(conv(x))
            z = torch.cat([x.mean(dim=2), x.amax(dim=2), x[:, :, -1]], dim=1)
            return torch.relu(self.hidden(z))

        def forward(self, x):
            return self.out(self.features(x))

        def export(self) -> dict:
            out = {}
            for j, conv in enumerate(self.convs):
                out[f"conv{j}.weight"] = conv.weight.detach().cpu().numpy().astype(np.float32)
                out[f"conv{j}.bias"] = conv.bias.detach().cpu().numpy().astype(np.float32)
            for name in ("hidden", "out"):
                lin = getattr(self, name)
                out[f"{name}.weight"] = lin.weight.detach().cpu().numpy().astype(np.float32)
                out[f"{name}.bias"] = lin.bias.detach().cpu().numpy().astype(np.float32)
            return out

    net = TemporalCNN()
    arch = {"window_frames": int(window_frames), "channels": list(channels), "strides": list(strides), "kernel": k,
            "hidden": hidden, "symmetrize": True, "input_channels": n_in, "clip": CLIP}
    if channel_set != DEFAULT_CHANNEL_SET:  # a base-set card names none (the cards written before the sets)
        arch["channel_set"] = channel_set
    return net, arch


def min_window_frames(strides=STRIDES, k: int = KERNEL) -> int:
    """The shortest window the network's convolutions fit in."""
    t = 1
    for s in reversed(tuple(strides)):
        t = (t - 1) * s + k
    return t


def cosine_rate(rate0: float, u: int, horizon: int) -> float:
    """The learning rate of update ``u`` (0-based) of ``horizon``: a cosine from ``rate0`` to 0. The
    fraction is formed first, as the detectors shipped before the fixed horizon were trained."""
    return rate0 * 0.5 * (1 + math.cos(math.pi * (u / horizon)))


CALIBRATION_UPDATES = 24  # throw-away updates that measure the rate before a run (when it has more updates)
BUDGET_MARGIN = 0.95  # the share of the wall-clock budget the horizon plans to fill


@dataclass
class TrainConfig:
    window_frames: int = 250  # 0.5 s
    batch_size: int = 512
    learning_rate: float = 2e-3
    weight_decay: float = 1e-4
    minutes: float = 15.0  # wall-clock budget of the optimisation
    max_updates: int = 100_000
    damaging_weight: float = 2.0  # extra weight of the windows of damaging flights
    keep_weight: float = 1.0  # weight of the windows labelled keep
    seed: int = 0
    torch_threads: int = 2
    mirror_augment: bool = True  # lane-mirror half of every batch
    channel_set: str = DEFAULT_CHANNEL_SET  # the network's inputs (monitors.learned.CHANNEL_SETS)


def train_network(fl: Flights, labels: np.ndarray, cfg: TrainConfig, val: tuple[Flights, np.ndarray] | None = None,
                  log=print, start: tuple | None = None, clock=time.perf_counter) -> tuple[object, dict, list[dict], dict]:
    """Cross-entropy on (window, label) pairs drawn uniformly over flights and decision steps, each
    batch half lane-mirrored. ``labels`` (F, steps) is the class per decision step (-1: not used).
    ``start`` = (net, arch) continues training that network instead of a new one. Torch runs on
    ``cfg.torch_threads`` threads (part of the numerics); the process's own count is restored after.

    The learning rate follows a cosine over a horizon of updates fixed before the first update
    (:func:`cosine_rate`): ``cfg.max_updates``, or fewer when the wall-clock budget ``cfg.minutes``
    at the rate measured on a throw-away copy of the network holds fewer. With a budget that holds
    ``cfg.max_updates`` the weights depend on the seed, the data and the thread count only, never on
    how fast the machine ran; a budget-set horizon is repeated exactly by ``--updates H`` with a
    larger ``--minutes``. At least one update is made. The budget still ends a run that slows down
    later; the returned schedule (``horizon_updates``, ``updates``, ``stopped_by``,
    ``calibrated_updates_per_s``, ``loop_s``) says which ended it. ``clock`` (seconds) is the wall
    clock the budget is read from."""
    import torch
    before = torch.get_num_threads()
    torch.set_num_threads(cfg.torch_threads)
    try:
        return _train_network(fl, labels, cfg, val, log, start, clock)
    finally:
        torch.set_num_threads(before)


def _train_network(fl: Flights, labels: np.ndarray, cfg: TrainConfig, val: tuple[Flights, np.ndarray] | None,
                   log, start: tuple | None, clock) -> tuple[object, dict, list[dict], dict]:
    """The optimisation of :func:`train_network`, on the threads it set."""
    import copy

    import torch
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    net, arch = start if start is not None else build_network(cfg.window_frames, channel_set=cfg.channel_set)
    channel_set = arch_channels(arch)[0]
    steps = labels.shape[1]
    ends = 1 + DECISION_FRAMES * np.arange(1, steps + 1)
    valid = np.argwhere(labels >= 0)
    w_flight = np.where(fl.damaging, cfg.damaging_weight, 1.0)
    ce = torch.nn.CrossEntropyLoss(reduction="none")

    def update(model, opt, gen, lr) -> float:
        for g in opt.param_groups:
            g["lr"] = lr
        pick = valid[gen.integers(0, len(valid), cfg.batch_size)]
        f, s = pick[:, 0], pick[:, 1]
        x = input_channels(windows(fl, f, ends[s], cfg.window_frames), channel_set)
        if not np.isfinite(x).all():
            raise ValueError("train_network: a training window holds a non-finite value (a diverged flight?)")
        y = labels[f, s].copy()
        m = gen.random(cfg.batch_size) < (0.5 if cfg.mirror_augment else 0.0)
        x[m] = mirror_channels(x[m])
        y[m] = np.where(y[m] == 0, 0, 3 - y[m])
        wt = w_flight[f] * np.where(y == 0, cfg.keep_weight, 1.0)
        xt, yt, wtt = torch.from_numpy(x), torch.from_numpy(y.astype(np.int64)), torch.from_numpy(wt.astype(np.float32))
        loss = (ce(model(xt), yt) * wtt).sum() / wtt.sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
        return loss.item()

    def adamw(model):
        return torch.optim.AdamW(model.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay)

    budget_s = 60.0 * cfg.minutes
    horizon, rate = max(1, int(cfg.max_updates)), None
    t_cal = clock()
    if horizon > CALIBRATION_UPDATES:  # the rate on a copy (its own optimiser and draws): the run is untouched
        probe = copy.deepcopy(net)
        opt_probe, gen = adamw(probe), np.random.default_rng([cfg.seed, 1])
        for j in range(CALIBRATION_UPDATES):
            if j == 2:  # the first updates warm torch up
                t_rate = clock()
            update(probe, opt_probe, gen, cfg.learning_rate)
        rate = (CALIBRATION_UPDATES - 2) / max(clock() - t_rate, 1e-9)
        left_s = budget_s - (clock() - t_cal)
        fit = max(1, int(BUDGET_MARGIN * rate * left_s))
        if fit < horizon:
            log(f"  {cfg.minutes:g} min at {rate:.1f} updates/s hold {fit} updates: the schedule's horizon "
                f"(of --updates {horizon}); --updates {fit} with a --minutes that holds them repeats this run")
            horizon = fit
        del probe, opt_probe
    opt = adamw(net)
    curve, running, u, stopped_by = [], None, 0, "updates"
    t0 = clock()
    while u < horizon:
        if u and clock() - t_cal >= budget_s:  # at least one update, however small the budget
            stopped_by = "minutes"
            log(f"  the {cfg.minutes:g}-minute budget ended the run at update {u} of {horizon}")
            break
        lv = update(net, opt, rng, cosine_rate(cfg.learning_rate, u, horizon))
        running = lv if running is None else 0.98 * running + 0.02 * lv
        u += 1
        if u % 200 == 0:
            row = {"update": u, "wall_s": round(clock() - t0, 1), "loss": round(running, 5)}
            if val is not None and u % 1000 == 0:
                row.update(validation_metrics(net, arch, *val))
            curve.append(row)
            log("  " + "  ".join(f"{k} {v}" for k, v in row.items()))
    if u and (not curve or curve[-1]["update"] != u):  # the last update, whatever the logging cadence
        curve.append({"update": u, "wall_s": round(clock() - t0, 1), "loss": round(running, 5)})
    schedule = {"horizon_updates": horizon, "updates": u, "stopped_by": stopped_by,
                "calibrated_updates_per_s": None if rate is None else round(rate, 2),
                "loop_s": round(clock() - t0, 4)}
    return net, arch, curve, schedule


def validation_metrics(net, arch, fl: Flights, labels: np.ndarray, n: int = 4096, seed: int = 1) -> dict:
    import torch
    rng = np.random.default_rng(seed)
    ends = 1 + DECISION_FRAMES * np.arange(1, labels.shape[1] + 1)
    valid = np.argwhere(labels >= 0)
    pick = valid[rng.integers(0, len(valid), n)]
    x = input_channels(windows(fl, pick[:, 0], ends[pick[:, 1]], arch["window_frames"]), arch_channels(arch)[0])
    y = labels[pick[:, 0], pick[:, 1]]
    with torch.no_grad():
        z = net(torch.from_numpy(x)).numpy()
    pred = z.argmax(axis=1)
    return {"val_acc": round(float((pred == y).mean()), 4),
            "val_keep_as_omf": round(float(((pred != 0) & (y == 0)).sum() / max(1, (y == 0).sum())), 5),
            "val_wrong_lane": round(float(((pred != 0) & (y != 0) & (pred != y)).sum() / max(1, (y != 0).sum())), 5)}


# ------------------------------------------------------------------ traces and the decision rule
def as_nets(weights, arch: dict | None = None) -> DetectorNets:
    """``weights`` as :class:`monitors.learned.DetectorNets`: already one, or one network's exported
    arrays (or ``CNNWeights``) with its architecture ``arch``."""
    if isinstance(weights, DetectorNets):
        return weights
    if arch is None:
        raise ValueError("as_nets: one network's weights need its architecture")
    w = weights if isinstance(weights, CNNWeights) else CNNWeights(weights, tuple(arch["strides"]),
                                                                   input_channels=arch_channels(arch)[1])
    return DetectorNets([(w, arch)])


def probability_traces(weights, arch: dict | None, fl: Flights, batch: int = 2048) -> np.ndarray:
    """(F, steps, 3) the numpy monitor's probabilities at every decision step of every keep-flight:
    what ``LearnedMonitor`` would output there (it sees the same observations until it acts).
    ``weights``: a :class:`DetectorNets` (``arch`` None), or one network and its architecture."""
    nets = as_nets(weights, arch)
    steps = fl.budget.shape[1] - 1
    ends = 1 + DECISION_FRAMES * np.arange(1, steps + 1)
    out = np.zeros((len(fl), steps, 3), np.float32)
    ff, ss = np.meshgrid(np.arange(len(fl)), np.arange(steps), indexing="ij")
    ff, ss = ff.ravel(), ss.ravel()
    for b in range(0, ff.size, batch):
        f, s = ff[b:b + batch], ss[b:b + batch]
        out[f, s] = nets.probabilities(windows(fl, f, ends[s], nets.window_frames))
    return out


def flown_steps(fl: Flights, steps: int) -> np.ndarray:
    """(F,) the decision steps of each keep flight a monitor acts in: up to its last actionable step
    and to the step its budget is spent (the env terminates the flight there), at most ``steps``."""
    spent_any = (fl.budget[:, 1:] >= 1.0).any(axis=1)
    spent = np.where(spent_any, np.argmax(fl.budget[:, 1:] >= 1.0, axis=1) + 1, steps)
    return np.minimum(decision_steps(fl), np.minimum(spent, steps))


def passivation_time_s(k: int) -> float:
    """When a passivation decided at trace step ``k`` is latched: the frame after the window the
    rule saw there (frame 1 + DECISION_FRAMES * (k + 1)), in s; the budget then is ``budget[:, k + 1]``."""
    return (1 + DECISION_FRAMES * (k + 1)) * FRAME_S


def replay_outcomes(traces: np.ndarray, fl: Flights, rule: DecisionRule) -> list[dict]:
    """The outcome records (hydro_env.outcome) of ``rule`` replayed on keep-flight traces, each up
    to the rule's first passivation, labelled ``damaging`` from the keep flight; the budget used
    after a passivation is approximated by the keep-flight's at that step."""
    steps = traces.shape[1]
    stops = flown_steps(fl, steps)
    out = []
    for f in range(len(fl)):
        stop = int(stops[f])
        k, lane = first_action(traces[f, :stop], rule)
        acted = k >= 0
        t = passivation_time_s(k) if acted else None
        kind = KIND_NAME[int(fl.kind[f])]
        o = flight_outcome(int(fl.seeds[f]), kind, int(fl.lane[f]), float(fl.onset_s[f]), float(fl.frequency_hz[f]),
                           float(fl.amplitude[f]), tuple(t if acted and lane == ln else None for ln in (1, 2)),
                           float(fl.budget[f, k + 1] if acted else fl.budget[f, stop]), stop * DECISION_FRAMES * FRAME_S)
        o["damaging"] = bool(fl.damaging[f])
        out.append(o)
    return out


NEAR_MISS_LEVELS = (0.5, 0.9, 0.98)


def near_misses(traces: np.ndarray, fl: Flights, levels=NEAR_MISS_LEVELS) -> dict:
    """How close the network comes to a bad passivation, whatever the rule: per probability level,
    the OMF flights where the *healthy* lane's probability reaches it at or after the onset
    (``wrong_lane``), the healthy flights where either lane's does (``healthy``), and the OMF flights
    where either lane's does before the onset (``before_onset``); each flight up to its last decision
    step or the step its keep flight spends the budget (where the env ends it). A margin measure for
    choosing among networks whose rules all come out clean on the tuning flights."""
    steps = traces.shape[1]
    t = (1 + DECISION_FRAMES * np.arange(1, steps + 1)) * FRAME_S
    live = np.arange(steps)[None, :] < flown_steps(fl, steps)[:, None]
    omf = fl.lane > 0
    after = t[None, :] >= fl.onset_s[:, None]
    p_any = np.maximum(traces[:, :, 1], traces[:, :, 2])
    p_wrong = np.where(fl.lane[:, None] == 1, traces[:, :, 2], traces[:, :, 1])
    m_wrong = np.where(live & after, p_wrong, 0.0).max(axis=1)
    m_before = np.where(live & ~after, p_any, 0.0).max(axis=1)
    m_healthy = np.where(live, p_any, 0.0).max(axis=1)
    out = {"omf_flights": int(omf.sum()), "healthy_flights": int((~omf).sum())}
    for q in levels:
        out[f"{q:g}"] = {"wrong_lane": int((m_wrong[omf] >= q).sum()), "healthy": int((m_healthy[~omf] >= q).sum()),
                         "before_onset": int((m_before[omf] >= q).sum())}
    return out


def replay(traces: np.ndarray, fl: Flights, rule: DecisionRule) -> dict:
    """The leaderboard row (evaluate.benchmark.scoring) of ``rule`` replayed on keep-flight traces."""
    return leaderboard_row(replay_outcomes(traces, fl, rule))


def tune_rule(traces: np.ndarray, fl: Flights, thresholds=None, persistences=(1, 2, 3, 4, 5, 6, 8, 10),
              margin_steps: int = 1) -> tuple[DecisionRule, list[dict]]:
    """The rule with the most right-lane catches among those with no false, early or wrong-lane
    passivation on the tuning flights *and* none with ``margin_steps`` steps less persistence (a
    margin against flights unlike the tuning ones); ties go to the lower median latency."""
    thresholds = thresholds or (0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.98, 0.99, 0.995, 0.998, 0.999)
    table = []
    for th in thresholds:
        for n in persistences:
            r = replay(traces, fl, DecisionRule(float(th), int(n)))
            table.append({"threshold": float(th), "persistence": int(n), **r})
    return select_rule(table, margin_steps), table


def select_rule(table: list[dict], margin_steps: int = 1) -> DecisionRule:
    """The choice of :func:`tune_rule` from its table (see there)."""
    clean = {(r["threshold"], r["persistence"]) for r in table if _bad(r) == 0}
    ths = {r["threshold"] for r in table}
    lower = {th: max([t for t in ths if t < th], default=th) for th in ths}  # each threshold's next looser one

    def margin_ok(r):  # the rule one step looser is clean too: one step less persistence, or at
        th, p = r["threshold"], r["persistence"]  # persistence 1 the next lower threshold
        return (th, p - margin_steps) in clean if p > margin_steps else (lower[th], p) in clean

    ok = [r for r in table if (r["threshold"], r["persistence"]) in clean and margin_ok(r)]
    if not ok:
        ok = [r for r in table if (r["threshold"], r["persistence"]) in clean]
    if not ok:  # no clean rule at all: the fewest bad passivations, and the caller is told
        fewest = min(_bad(r) for r in table)
        ok = [r for r in table if _bad(r) == fewest]
        print(f"  select_rule: no rule is free of false / early / wrong-lane passivations on the tuning flights; "
              f"the best has {fewest}", flush=True)

    best = max(ok, key=lambda r: (r["damaging_detected"], r["omf_detected"], -_latency(r)))
    return DecisionRule(best["threshold"], best["persistence"])


def select_checkpoint(rows: list[dict]) -> int:
    """The index of the best of several networks, each given by the leaderboard row of its own chosen
    rule on the tuning flights: free of false / early / wrong-lane passivations first, then the most
    damaging OMFs caught, the most OMFs caught, the lowest median latency; on a tie the later one."""
    keys = [(-_bad(r), r["damaging_detected"], r["omf_detected"], -_latency(r), i)
            for i, r in enumerate(rows)]
    return max(keys)[-1]


def _latency(row: dict) -> float:
    """A row's median latency in periods, for sorting (none: last)."""
    v = row["latency_periods_median"]
    return 1e9 if v is None or not math.isfinite(v) else v


def _bad(row: dict) -> int:
    """False, early and wrong-lane passivations of a leaderboard row."""
    return row["false_passivations"] + row["early_passivations"] + row["wrong_lane"]


# ------------------------------------------------------------------ the whole recipe
def write_detector(folder: str, weights, arch: dict | None, rule: DecisionRule, card: dict,
                   files: dict | None = None, member_cards: list[dict] | None = None) -> None:
    """detector.npz (float arrays only) and detector.json (architecture, or an ensemble's members
    with theirs; rule; card; strict JSON), atomically, and ``files`` (name -> JSON-able object:
    curve.json, rule_table.json) beside them. ``weights``/``arch`` as :func:`as_nets` takes them;
    ``member_cards``: what detector.json says of each member of an ensemble."""
    nets = as_nets(weights, arch)
    os.makedirs(folder, exist_ok=True)
    tmp = os.path.join(folder, "detector.tmp.npz")
    np.savez(tmp, **nets.arrays())
    os.replace(tmp, os.path.join(folder, "detector.npz"))
    doc = {"format": "hydro-omf learned detector 1", **nets.card_fields(member_cards),
           "decision_rule": dataclasses.asdict(rule), **card}
    atomic_write_json(os.path.join(folder, "detector.json"), doc)
    for name, obj in (files or {}).items():
        atomic_write_json(os.path.join(folder, name), obj, indent=1)
