"""A learned OMF monitor: a small temporal CNN over the last ``window_frames`` computer frames, run
in numpy (no torch, no SB3), and a decision rule that turns its per-step class probabilities into a
latched passivation.

Inputs. The monitor keeps its own history of the 500 Hz frames it is shown (the env's observation
holds the last 10; every step brings 10 new ones), starting filled with the first frame as the env
does. :func:`input_channels` turns a window of physical frames (``monitors.base.frames``) into
``N_CHANNELS`` channels: per lane the LVDT (absolute and window-detrended), the chamber pressure
difference and the commanded current; the surface command (absolute and detrended); and the
lane-to-lane differences of LVDT, pressure difference and current, each scaled to ~unit size and
clipped to +-``CLIP``. The lane differences carry the force fight; the per-lane channels, which
lane's own loop is disturbed. That is the ``base`` channel set; ``valve_residual`` adds each lane's
valve-model velocity residual (``monitors.residual.valve_velocity_residual_in_s``), which tells the
failed lane from the healthy one where the force fight alone does not (``CHANNEL_SETS``; a
network's architecture names its set, none meaning ``base``).

Network (``TemporalCNN`` in ``train/detector.py``, the weights exported to ``detector.npz``): a stack
of valid 1-D convolutions with ReLU, kernel ``k`` and strides ``strides``, then the mean and the max
over time of the last feature map and its last column, a ReLU hidden layer and three logits: keep,
lane 1 failed, lane 2 failed. ``symmetrize`` (default on) averages the network with its lane
mirror (lanes swapped in the input, classes 1 and 2 swapped in the output), so the two lanes are
judged by the same function.

Ensembles (``DetectorNets``): a detector may hold several such networks (``python -m train --algo
ensemble``); its probabilities are their mean, each member on its own window. A *gated* detector
(``python -m train --algo gated``) splits its networks into an isolator and a gate: the lane
probabilities are the isolator's mean, each capped by the gate's mean probability that some lane has
failed (``DetectorNets.gated``), so it passivates only where both agree that there is an OMF and the
isolator names the lane.

Decision rule (``DecisionRule``): passivate lane k once P(lane k) >= ``threshold`` for
``persistence`` consecutive decision steps, the same lane each time; at most once per flight
(latched, the monitor keeps afterwards). ``threshold`` and ``persistence`` are chosen on the
tuning suites only (``dev``, ``stress_dev``, ``wide_dev``; ``python -m train --algo supervised``
writes them into ``detector.json``).
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass

import numpy as np

from .base import COMMAND, CURRENT, DELTA_P, LVDT, frames
from .residual import valve_velocity_residual_in_s

N_CHANNELS = 13  # the "base" channel set's
FRAMES_PER_STEP = 10  # the default env's window and decision period (frames of 2 ms)
CLIP = 20.0
CHANNEL_NAMES = ("lvdt_1", "lvdt_2", "lvdt_1_detrended", "lvdt_2_detrended", "delta_p_1", "delta_p_2",
                 "current_1", "current_2", "command", "command_detrended", "lvdt_difference",
                 "delta_p_difference", "current_difference")
# the lane mirror: channel j of the mirrored input is channel MIRROR[j] of the input, with sign MIRROR_SIGN[j]
MIRROR = np.array([1, 0, 3, 2, 5, 4, 7, 6, 8, 9, 10, 11, 12])
MIRROR_SIGN = np.array([1, 1, 1, 1, 1, 1, 1, 1, 1, 1, -1, -1, -1], dtype=np.float32)
# "valve_residual" adds, per lane, the on-board valve model's velocity residual
# (monitors.residual.valve_velocity_residual_in_s) over 0.25 in/s
VALVE_RESIDUAL_SCALE_IN_S = 0.25


def _valve_residual_channels(w: np.ndarray) -> list:
    """The two channels ``valve_residual`` adds to the base set, of a (..., T, 9) float32 window."""
    return [valve_velocity_residual_in_s(w[..., LVDT[j]], w[..., CURRENT[j]], w[..., DELTA_P[j]])
            / VALVE_RESIDUAL_SCALE_IN_S for j in (0, 1)]


# each set: its channel names, its lane mirror (as MIRROR / MIRROR_SIGN) and the channels it adds to
# the base set's (None: none)
CHANNEL_SETS = {
    "base": {"names": CHANNEL_NAMES, "mirror": MIRROR, "sign": MIRROR_SIGN, "extra": None},
    "valve_residual": {"names": CHANNEL_NAMES + ("valve_residual_1", "valve_residual_2"),
                       "mirror": np.concatenate([MIRROR, [14, 13]]),
                       "sign": np.concatenate([MIRROR_SIGN, np.ones(2, np.float32)]),
                       "extra": _valve_residual_channels},
}
DEFAULT_CHANNEL_SET = "base"  # what a detector whose architecture names none takes


def _channel_set(channel_set: str) -> dict:
    """The entry of ``CHANNEL_SETS`` named ``channel_set`` (ValueError naming the allowed sets otherwise)."""
    if channel_set not in CHANNEL_SETS:
        raise ValueError(f"channel_set must be one of {list(CHANNEL_SETS)}, got {channel_set!r}")
    return CHANNEL_SETS[channel_set]


def n_channels(channel_set: str = DEFAULT_CHANNEL_SET) -> int:
    """The number of input channels of ``channel_set`` (ValueError naming the allowed sets otherwise)."""
    return len(_channel_set(channel_set)["names"])


def arch_channels(arch: dict) -> tuple[str, int]:
    """(channel set, number of input channels) of a network architecture (none named: the base set)."""
    channel_set = arch.get("channel_set", DEFAULT_CHANNEL_SET)
    return channel_set, n_channels(channel_set)


def channel_list(w, detrend) -> list:
    """The ``N_CHANNELS`` channels of the base set, unclipped, of a (..., T, 9) window of physical
    frames ``w`` (numpy or torch: ``detrend(x)`` takes each series' mean over time off)."""
    lv1, lv2 = w[..., LVDT[0]], w[..., LVDT[1]]  # in
    dp1, dp2 = w[..., DELTA_P[0]], w[..., DELTA_P[1]]  # psi
    i1, i2 = w[..., CURRENT[0]], w[..., CURRENT[1]]  # mA
    cmd = w[..., COMMAND]  # deg
    return [lv1 / 1.0, lv2 / 1.0, detrend(lv1) / 0.05, detrend(lv2) / 0.05, dp1 / 1000.0, dp2 / 1000.0,
            i1 / 2.0, i2 / 2.0, cmd / 10.0, detrend(cmd) / 5.0, (lv1 - lv2) / 0.005, (dp1 - dp2) / 500.0,
            (i1 - i2) / 0.5]


def input_channels(window: np.ndarray, channel_set: str = DEFAULT_CHANNEL_SET) -> np.ndarray:
    """(C, T) float32 network input of ``channel_set`` (C = ``n_channels(channel_set)``) from a (T, 9)
    window of physical frames, or a batch (B, C, T) from (B, T, 9)."""
    extra = _channel_set(channel_set)["extra"]
    w = np.asarray(window, dtype=np.float32)
    chans = channel_list(w, lambda x: x - x.mean(axis=-1, keepdims=True))
    if extra is not None:
        chans += extra(w)
    return np.clip(np.stack(chans, axis=-2), -CLIP, CLIP)


def mirror_channels(x: np.ndarray) -> np.ndarray:
    """The lane mirror of a network input (..., C, T) of any channel set (told apart by C): lanes swapped."""
    sets = [v for v in CHANNEL_SETS.values() if len(v["names"]) == x.shape[-2]]
    if not sets:
        raise ValueError(f"mirror_channels: an input of {x.shape[-2]} channels; the channel sets have "
                         f"{[len(v['names']) for v in CHANNEL_SETS.values()]}")
    return x[..., sets[0]["mirror"], :] * sets[0]["sign"][:, None]


# ------------------------------------------------------------------ the network in numpy
def _conv1d_relu(x: np.ndarray, w2: np.ndarray, b: np.ndarray, k: int, stride: int) -> np.ndarray:
    """Valid 1-D convolution + ReLU as one matrix product: x (B, T, C_in) time-major, w2 (C_in * K,
    C_out) -> (B, T_out, C_out)."""
    bsz, t, c = x.shape
    t_out = (t - k) // stride + 1
    s0, s1, s2 = x.strides
    win = np.lib.stride_tricks.as_strided(x, (bsz, t_out, k, c), (s0, stride * s1, s1, s2))
    y = np.ascontiguousarray(win).reshape(bsz * t_out, k * c) @ w2  # a copy: BLAS wants it contiguous
    y += b
    np.maximum(y, 0.0, out=y)
    return y.reshape(bsz, t_out, -1)


class CNNWeights:
    """The exported network: conv weights/biases per layer, strides, head weights (``detector.npz``)."""

    def __init__(self, arrays: dict, strides: tuple[int, ...], what: str = "detector.npz",
                 input_channels: int = N_CHANNELS):
        n = len(strides)
        need = [f"conv{j}.{p}" for j in range(n) for p in ("weight", "bias")] + [
            f"{h}.{p}" for h in ("hidden", "out") for p in ("weight", "bias")]
        missing = [k for k in need if k not in arrays]
        if missing:
            raise ValueError(f"{what}: the weights lack {missing[:4]} (a network of {n} convolutions needs {need})")
        self.arrays = {k: np.asarray(arrays[k], np.float32) for k in need}
        self.convs = [(self.arrays[f"conv{j}.weight"], self.arrays[f"conv{j}.bias"]) for j in range(n)]
        # (C_out, C_in, K) -> (K * C_in, C_out), matching the (time, channel) windows of _conv1d_relu
        self._w2 = [np.ascontiguousarray(w.transpose(2, 1, 0).reshape(-1, w.shape[0])) for w, _b in self.convs]
        self.strides = tuple(int(s) for s in strides)
        self.hidden = (self.arrays["hidden.weight"], self.arrays["hidden.bias"])
        self.out = (self.arrays["out.weight"], self.arrays["out.bias"])
        if self.convs[0][0].shape[1] != int(input_channels):
            raise ValueError(f"{what}: the weights take {self.convs[0][0].shape[1]} input channels, the "
                             f"architecture's channel set makes {int(input_channels)}")

    def logits(self, x: np.ndarray) -> np.ndarray:
        """(B, 3) logits from (B, N_CHANNELS, T) inputs."""
        h = np.ascontiguousarray(np.swapaxes(x.astype(np.float32, copy=False), 1, 2))  # (B, T, C)
        for (w, b), w2, s in zip(self.convs, self._w2, self.strides):
            h = _conv1d_relu(h, w2, b, w.shape[2], s)
        z = np.concatenate([h.mean(axis=1), h.max(axis=1), h[:, -1, :]], axis=1)
        z = np.maximum(z @ self.hidden[0].T + self.hidden[1], 0.0)
        return z @ self.out[0].T + self.out[1]

    def receptive_frames(self, k: int) -> int:
        r, j = 1, 1
        for s in self.strides:
            r += (k - 1) * j
            j *= s
        return r


def softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


def probabilities(net: CNNWeights, x: np.ndarray, symmetrize: bool = True) -> np.ndarray:
    """(B, 3) class probabilities (keep, lane 1, lane 2) of inputs (B, N_CHANNELS, T)."""
    if not symmetrize:
        return softmax(net.logits(x))
    p = softmax(net.logits(np.concatenate([x, mirror_channels(x)])))  # both in one pass
    b = x.shape[0]
    return 0.5 * (p[:b] + p[b:][:, [0, 2, 1]])


# ------------------------------------------------------------------ one network or an ensemble
ARCH_KEYS = ("window_frames", "channels", "strides", "kernel", "hidden")
MEMBER_PREFIX = "member{}."  # an ensemble's detector.npz keys: member0.conv0.weight, ...


def check_architecture(arch, what: str) -> dict:
    """``arch`` if it is a network architecture this code runs (the keys of ``ARCH_KEYS``, the input
    channels and clip of this code); ValueError naming ``what`` otherwise."""
    if not isinstance(arch, dict) or any(k not in arch for k in ARCH_KEYS):
        raise ValueError(f"{what}: no architecture with {list(ARCH_KEYS)}")
    try:
        channel_set, n = arch_channels(arch)
    except ValueError as exc:
        raise ValueError(f"{what}: {exc}") from None
    if int(arch.get("input_channels", n)) != n or float(arch.get("clip", CLIP)) != CLIP:
        raise ValueError(f"{what}: the network takes {arch.get('input_channels')} channels clipped at "
                         f"{arch.get('clip')}; this code makes {n} ({channel_set!r}) clipped at {CLIP}")
    return arch


GATING_ROLES = ("isolator", "gate")


def check_gating(gating, n_members: int) -> dict | None:
    """``gating`` (None, or {"isolator": [member indices], "gate": [member indices]}: two non-empty
    lists that split ``range(n_members)``) as a plain dict; ValueError naming ``gating`` otherwise."""
    if gating is None:
        return None
    ok = isinstance(gating, dict) and set(gating) == set(GATING_ROLES) and all(
        isinstance(gating[r], list) and gating[r] and all(isinstance(j, int) and not isinstance(j, bool)
                                                          for j in gating[r]) for r in GATING_ROLES)
    if not ok or sorted(gating["isolator"] + gating["gate"]) != list(range(n_members)):
        raise ValueError(f"gating must be {{'isolator': [...], 'gate': [...]}}: two non-empty lists of member "
                         f"indices that split 0..{n_members - 1} between them, got {gating!r}")
    return {r: [int(j) for j in gating[r]] for r in GATING_ROLES}


class DetectorNets:
    """A detector's networks: one, or an ensemble of several whose class probabilities are averaged.

    Each member sees the last ``window_frames`` frames of its own architecture (the ensemble's window
    is its members' longest) and is lane-mirror symmetrised if its architecture says so. An ensemble
    of networks trained apart (other seeds, data or fine-tuning) is rarely confidently wrong where
    its members disagree: the mean softens a lane one member alone would have declared.
    """

    def __init__(self, members: list[tuple[CNNWeights, dict]], gating: dict | None = None):
        if not members:
            raise ValueError("DetectorNets: at least one network is needed")
        self.members = [(w, dict(a)) for w, a in members]
        self.window_frames = max(int(a["window_frames"]) for _w, a in self.members)
        self.gating = check_gating(gating, len(self.members))

    @property
    def is_ensemble(self) -> bool:
        return len(self.members) > 1

    @property
    def is_gated(self) -> bool:
        return self.gating is not None

    def member_probabilities(self, windows: np.ndarray) -> list:
        """Each member's (B, 3) class probabilities of (B, T, 9) physical windows, in member order."""
        return [probabilities(w, input_channels(windows[:, -int(a["window_frames"]):], arch_channels(a)[0]),
                              bool(a.get("symmetrize", True))) for w, a in self.members]

    def probabilities(self, windows: np.ndarray) -> np.ndarray:
        """(B, 3) class probabilities (keep, lane 1, lane 2) of (B, T, 9) physical windows, T >= ``window_frames``."""
        return self.combine(self.member_probabilities(windows))

    def combine(self, member_probabilities: list) -> np.ndarray:
        """The detector's probabilities from its members' (in member order): their mean, or for a gated
        detector :meth:`gated` of the isolator's and the gate's means. The one definition: the monitor
        and the offline traces of ``train.ensemble`` both combine through here."""
        if self.gating is None:
            return self.mean(member_probabilities)
        return self.gated(self.mean([member_probabilities[j] for j in self.gating["isolator"]]),
                          self.mean([member_probabilities[j] for j in self.gating["gate"]]))

    @staticmethod
    def gated(p_isolator: np.ndarray, p_gate: np.ndarray) -> np.ndarray:
        """(..., 3) probabilities of a gated detector: P(lane k) = min(isolator's P(lane k), 1 - gate's
        P(keep)), k = 1, 2, and P(keep) the rest (>= 0, since the two lanes' sum is at most the
        isolator's). The rule's threshold then holds only where the gate, too, is that sure of an OMF in
        some lane; the lane is the isolator's alone."""
        cap = 1.0 - p_gate[..., 0]
        lanes = np.minimum(p_isolator[..., 1:3], cap[..., None])
        return np.concatenate([1.0 - lanes.sum(axis=-1, keepdims=True), lanes], axis=-1)

    @staticmethod
    def mean(member_probabilities: list) -> np.ndarray:
        """The mean of several networks' probabilities, in member order (an ensemble's; a gated
        detector's isolator's and gate's)."""
        out = member_probabilities[0]
        for p in member_probabilities[1:]:
            out = out + p
        return out / len(member_probabilities)

    @staticmethod
    def member_origins(card: dict) -> list[dict]:
        """What an ensemble's detector.json says of each member, its architecture left out
        (``card_fields`` puts it back); [] for a one-network card."""
        return [{k: v for k, v in m.items() if k != "architecture"} for m in card.get("members", [])]

    # the detector.npz / detector.json form: a single network keeps the original layout
    def arrays(self) -> dict:
        if not self.is_ensemble:
            return dict(self.members[0][0].arrays)
        return {MEMBER_PREFIX.format(j) + k: v for j, (w, _a) in enumerate(self.members) for k, v in w.arrays.items()}

    def card_fields(self, member_cards: list[dict] | None = None) -> dict:
        if not self.is_ensemble:
            return {"architecture": self.members[0][1]}
        cards = member_cards or [{} for _ in self.members]
        out = {"members": [{**c, "architecture": a} for c, (_w, a) in zip(cards, self.members)]}
        return {**out, "gating": self.gating} if self.gating is not None else out

    @staticmethod
    def from_card(card: dict, arrays: dict, what: str = "detector") -> "DetectorNets":
        """The networks a detector.json (``card``) and its detector.npz (``arrays``) describe."""
        if "members" in card:
            members = card["members"]
            if not isinstance(members, list) or not members:
                raise ValueError(f"{what}: 'members' must be a non-empty list of member networks")
            out = []
            for j, m in enumerate(members):
                arch = check_architecture(m.get("architecture") if isinstance(m, dict) else None,
                                          f"{what}: members[{j}]")
                pre = MEMBER_PREFIX.format(j)
                sub = {k[len(pre):]: v for k, v in arrays.items() if k.startswith(pre)}
                out.append((CNNWeights(sub, tuple(arch["strides"]), f"{what}: members[{j}]", arch_channels(arch)[1]),
                            arch))
            try:
                return DetectorNets(out, card.get("gating"))
            except ValueError as exc:
                raise ValueError(f"{what}: {exc}") from None
        arch = check_architecture(card.get("architecture"), what)
        return DetectorNets([(CNNWeights(arrays, tuple(arch["strides"]), what, arch_channels(arch)[1]), arch)])


# ------------------------------------------------------------------ the decision rule
@dataclass(frozen=True)
class DecisionRule:
    """Passivate lane k after ``persistence`` consecutive steps with P(lane k) >= ``threshold``."""

    threshold: float = 0.9
    persistence: int = 3

    def __post_init__(self):
        if not (isinstance(self.threshold, (int, float)) and 0.0 < self.threshold <= 1.0):
            raise ValueError(f"DecisionRule.threshold must be a number in (0, 1], got {self.threshold!r}")
        if not (isinstance(self.persistence, (int, np.integer)) and 1 <= self.persistence <= 10_000):
            raise ValueError(f"DecisionRule.persistence must be an integer in [1, 10000], got {self.persistence!r}")


class RuleState:
    """The decision rule's memory over one flight: the lane of the current run and its length."""

    def __init__(self, rule: DecisionRule):
        self.rule = rule
        self.lane, self.run = 0, 0

    def update(self, p: np.ndarray) -> int:
        """Feed one step's (keep, lane 1, lane 2) probabilities; the lane to passivate now, or 0."""
        lane = 1 if p[1] >= p[2] else 2
        if max(p[1], p[2]) >= self.rule.threshold:
            self.run = self.run + 1 if lane == self.lane else 1
            self.lane = lane
            return lane if self.run >= self.rule.persistence else 0
        self.lane, self.run = 0, 0
        return 0


def first_action(probs: np.ndarray, rule: DecisionRule) -> tuple[int, int]:
    """(step, lane) of the rule's first passivation on a (steps, 3) probability trace, (-1, 0) if none:
    what :meth:`LearnedMonitor.act` does, for replaying traces offline."""
    state = RuleState(rule)
    for k in range(probs.shape[0]):
        lane = state.update(probs[k])
        if lane:
            return k, lane
    return -1, 0


# ------------------------------------------------------------------ the monitor
DETECTOR_FILES = ("detector.json", "detector.npz")


def is_detector(path: str) -> bool:
    """Whether ``path`` is a learned detector: a folder with detector.json + detector.npz, or one of them."""
    folder = path if os.path.isdir(path) else os.path.dirname(path)
    return all(os.path.isfile(os.path.join(folder, f)) for f in DETECTOR_FILES) and (
        os.path.isdir(path) or os.path.basename(path) in DETECTOR_FILES)


def load_nets(path: str, what: str = "detector") -> tuple[DetectorNets, dict]:
    """(networks, card) of a detector folder (or one of its two files), read as data only: JSON and an
    ``.npz`` of float arrays (``allow_pickle=False``); ValueError naming ``what`` otherwise."""
    if not isinstance(path, str) or not path or not is_detector(path):
        raise ValueError(f"{what} {path!r} is not a learned detector: expected a folder with {list(DETECTOR_FILES)} "
                         f"(written by python -m train --algo supervised|bc|dagger|finetune|retune|ensemble)")
    folder = path if os.path.isdir(path) else os.path.dirname(path)
    with open(os.path.join(folder, "detector.json")) as fh:
        card = json.load(fh)
    with np.load(os.path.join(folder, "detector.npz"), allow_pickle=False) as z:
        nets = DetectorNets.from_card(card, {k: z[k] for k in z.files}, f"{what} {path!r}")
    return nets, card


class LearnedMonitor:
    """A learned detector (a folder written by ``python -m train --algo supervised|bc|dagger|ensemble``) as a
    monitor. Loads only JSON and an ``.npz`` of float arrays (``allow_pickle=False``): no code runs."""

    def __init__(self, path: str, rule: DecisionRule | None = None, name: str | None = None):
        folder = path if os.path.isdir(path) else os.path.dirname(path)
        self.nets, self.card = load_nets(path, "LearnedMonitor")
        self.window_frames = self.nets.window_frames
        self.rule = rule or DecisionRule(**self.card["decision_rule"])
        self.name = name or self.card.get("name", os.path.basename(os.path.normpath(folder)))
        self._hist: np.ndarray | None = None
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self._hist = None
        self._state, self._acted = RuleState(self.rule), False
        self._first = True
        self.last_probabilities = np.array([1.0, 0.0, 0.0])

    def push(self, obs: np.ndarray) -> np.ndarray:
        """Append the observation's frames to the history; the current (window_frames, 9) window."""
        f = frames(obs)
        if f.shape[0] != FRAMES_PER_STEP:
            raise ValueError(f"LearnedMonitor: an observation of {f.shape[0]} frames; it needs the default env's "
                             f"{FRAMES_PER_STEP}-frame window with a decision every {FRAMES_PER_STEP} frames")
        if self._hist is None:  # the env starts its window filled with the first frame: so does the monitor
            self._hist = np.repeat(f[:1], self.window_frames, axis=0)
            self._seen = f.copy()
        else:
            self._seen = f
        self._hist = np.concatenate([self._hist, f], axis=0)[-self.window_frames:]
        return self._hist

    def probabilities(self, obs: np.ndarray) -> np.ndarray:
        window = self.push(obs)
        p = self.nets.probabilities(window[None])[0]
        self.last_probabilities = p
        return p

    def act(self, obs: np.ndarray) -> int:
        if self._acted:
            return 0
        p = self.probabilities(obs)
        if self._first:  # the reset observation (the first frame repeated): only fills the history, as
            self._first = False  # the offline replay, which starts at the first step's window, assumes
            return 0
        lane = self._state.update(p)
        self._acted = lane != 0  # latched: the monitor keeps from now on
        return lane
