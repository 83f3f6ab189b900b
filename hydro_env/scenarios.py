"""Seeded, reproducible flight scenarios: explicit, serialisable objects that suites fix and replay.

A :class:`Scenario` is everything one flight needs, as data: the surface command (a tuple of
:class:`Segment`: hold, step, ramp, doublet, sine sweep), the hinge-moment schedule
(:class:`HingeMoment`), per-actuator tolerance values drawn around the thesis set (``ff_gen.m``),
sensor noise and quantisation (:class:`SensorNoise`) and at most one OMF (thesis 4.3), or none for a
healthy flight. It turns into per-frame arrays (:meth:`Scenario.command_deg`,
:meth:`Scenario.hinge_moment_inlbf`), a parameter set (:meth:`Scenario.parameter_values`) and a
:class:`hydro_env.OMF` (:meth:`Scenario.omf_object`), and round-trips through JSON exactly.

:class:`ScenarioGenerator` draws scenarios from a seed with ``numpy.random.default_rng`` only
(one independent stream per part, so changing e.g. the manoeuvre mix leaves the OMF draws alone);
every drawn float is rounded to 10 significant digits, so the same seed gives the same scenario on
any machine.

>>> gen = ScenarioGenerator()
>>> s = gen.sample(7)
>>> Scenario.from_json(s.to_json()) == s
True
>>> s.command_deg().shape
(5000,)
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .checks import MAX_DURATION_S
from .checks import choice as _choice_of
from .checks import integer as _integer
from .checks import known_keys as _check_keys
from .checks import number as _number
from .checks import pair as _pair
from .params import TOLERANCE_DELTAS, PlantParameters, calibrated, thesis_nominal, with_neutral_chamber_volumes
from .plant import failures as FL
from .simulate import OMF

_NOMINAL = thesis_nominal()
COMMAND_MIN_DEG = float(_NOMINAL["command_min_deg"])  # -25 deg (3.2.1.3)
COMMAND_MAX_DEG = float(_NOMINAL["command_max_deg"])  # +15 deg
RATE_LIMIT_DEG_S = float(_NOMINAL["rate_limit_deg_s"])  # 40 deg/s (3.2.1.3.1)
FRAME_PERIOD_S = float(_NOMINAL["frame_period_s"])  # 2 ms computer frame (T_ES)
MAX_HINGE_MOMENT_INLBF = 23200.0  # thesis 4.1.1: the tests load the surface with 50 % of it
DEFAULT_HM_LIMIT_INLBF = 0.5 * MAX_HINGE_MOMENT_INLBF
MAX_SWEEP_FREQUENCY_HZ = 25.0  # command sweeps: far above the loop bandwidth, 20 frames a period
MAX_OMF_FREQUENCY_HZ = 250.0  # Nyquist of the 500 Hz computer frame
MAX_OMF_AMPLITUDE = {"electrical_solid": 1000.0, "electrical_liquid": 1000.0,  # mA
                     "lvdt_solid": 2.0, "lvdt_liquid": 2.0,  # in (about the stroke)
                     "spring_rupture": 1000.0}  # unused by the plant
OMF_KINDS = tuple(k for k in FL.FAILURE_TYPES if k != "none")
WAVEFORMS = tuple(FL.WAVEFORMS)
SEGMENT_KINDS = ("hold", "step", "ramp", "doublet", "sine_sweep")
SWEEP_LAWS = ("linear", "log")
SEGMENT_FIELDS = {  # the fields each kind needs besides kind, start_s, duration_s
    "hold": (),  # keep the current level
    "step": ("level_deg",),  # jump to level_deg (through the computer's rate limiter) and stay
    "ramp": ("level_deg",),  # straight line from the current level to level_deg over duration_s
    "doublet": ("amplitude_deg",),  # +A for the first half, -A for the second, around the level
    "sine_sweep": ("amplitude_deg", "f0_hz", "f1_hz", "sweep"),  # A sin(phase(t)), f0 -> f1
}
_OPTIONAL_SEGMENT_FIELDS = ("level_deg", "amplitude_deg", "f0_hz", "f1_hz", "sweep")

# ff_gen.m's parameters and deltas (hydro_env.params.TOLERANCE_DELTAS): each actuator draws within them
TOLERANCE_NAMES = tuple(TOLERANCE_DELTAS)
_TOLERANCE_MAY_BE_ZERO = ("supply_loss_gain_psi_s_per_in3", "friction_lbf", "piston_damping_lbf_s_per_in",
                          "backlash_rad")
# scale above which ff_gen's absolute L0/C/R deltas can open the kinematic triangle (eq 3.8) over the stroke
MAX_TOLERANCE_SCALE = 4.0

_EPS_S = 1e-9


# ---------------------------------------------------------------------------------------------- helpers
class FrozenDict(dict):
    """A read-only, hashable, picklable dict (JSON-serialisable as a plain dict)."""

    def _ro(self, *a, **k):
        raise TypeError("FrozenDict is read-only")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _ro

    def __hash__(self):
        return hash(tuple(sorted(self.items())))

    def __reduce__(self):
        return (FrozenDict, (dict(self),))

    def __repr__(self):
        return f"FrozenDict({dict.__repr__(self)})"


def _r(x: float) -> float:
    """10 significant digits: platform ulp differences vanish and JSON stays short."""
    return float(f"{x:.10g}")


def _t(x: float) -> float:
    """Times to the microsecond."""
    return round(float(x), 6) + 0.0


def _set(obj, name, value):
    object.__setattr__(obj, name, value)


def _weights(name: str, w, allowed: Sequence[str]) -> FrozenDict:
    _check_keys(name, w, allowed)
    out = {k: _number(f"{name}[{k!r}]", v, 0.0) for k, v in w.items()}
    if not sum(out.values()) > 0:
        raise ValueError(f"{name}: the weights must not all be zero (keys from {list(allowed)}, values >= 0)")
    return FrozenDict(out)


def _pick(rng: np.random.Generator, weights: Mapping[str, float], order: Sequence[str]) -> str:
    """Weighted choice by a cumulative sum in a fixed key order (no platform-dependent path)."""
    keys = [k for k in order if weights.get(k, 0.0) > 0]
    total = math.fsum(weights[k] for k in keys)
    u = rng.random() * total
    acc = 0.0
    for k in keys:
        acc += weights[k]
        if u < acc:
            return k
    return keys[-1]


def _fit_amplitude(a: float, level: float) -> float:
    """|a| rounded and reduced so that level +- a stays within the command limits."""
    room = min(level - COMMAND_MIN_DEG, COMMAND_MAX_DEG - level)
    a = _r(max(0.0, min(abs(a), room * (1 - 1e-8))))
    while a > 0 and not (COMMAND_MIN_DEG <= level - a and level + a <= COMMAND_MAX_DEG):
        a = _r(a * (1 - 1e-8))
    return a


def _log_uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    return _r(10.0 ** rng.uniform(math.log10(lo), math.log10(hi))) if hi > lo else _r(lo)


# ---------------------------------------------------------------------------------------------- parts
@dataclass(frozen=True)
class Segment:
    """One command manoeuvre (aircraft degrees, + = trailing edge down), see SEGMENT_FIELDS.

    ``hold`` keeps the current level; ``step`` jumps to ``level_deg``; ``ramp`` goes linearly from
    the current level to ``level_deg`` (at most 40 deg/s, 3.2.1.3.1); ``doublet`` adds
    +``amplitude_deg`` then -``amplitude_deg`` (half the duration each) to the level; ``sine_sweep``
    adds ``amplitude_deg`` sin(phase) with the frequency going ``f0_hz`` -> ``f1_hz``, ``sweep``
    linear or log. Between segments the level holds; before the first it is 0 (the plant at rest).
    """

    kind: str
    start_s: float
    duration_s: float
    level_deg: float | None = None
    amplitude_deg: float | None = None
    f0_hz: float | None = None
    f1_hz: float | None = None
    sweep: str | None = None

    def __post_init__(self, where: str = "segment"):
        _choice_of(f"{where}.kind", self.kind, SEGMENT_KINDS)
        _set(self, "start_s", _number(f"{where}.start_s", self.start_s, 0.0))
        _set(self, "duration_s", _number(f"{where}.duration_s", self.duration_s, 0.0))
        need = SEGMENT_FIELDS[self.kind]
        for f in _OPTIONAL_SEGMENT_FIELDS:
            v = getattr(self, f)
            if f not in need and v is not None:
                raise ValueError(f"{where}: field {f!r} does not apply to kind {self.kind!r}; "
                                 f"allowed fields: {['kind', 'start_s', 'duration_s', *need]}")
            if f in need and v is None:
                raise ValueError(f"{where}: kind {self.kind!r} needs field {f!r}")
        if self.level_deg is not None:
            _set(self, "level_deg", _number(f"{where}.level_deg", self.level_deg, COMMAND_MIN_DEG, COMMAND_MAX_DEG))
        if self.amplitude_deg is not None:
            span = COMMAND_MAX_DEG - COMMAND_MIN_DEG
            _set(self, "amplitude_deg", _number(f"{where}.amplitude_deg", self.amplitude_deg, -span, span))
        for f in ("f0_hz", "f1_hz"):
            if getattr(self, f) is not None:
                _set(self, f, _number(f"{where}.{f}", getattr(self, f), 0.0, MAX_SWEEP_FREQUENCY_HZ, lo_open=True))
        if self.sweep is not None:
            _choice_of(f"{where}.sweep", self.sweep, SWEEP_LAWS)
        if self.kind in ("doublet", "sine_sweep") and self.duration_s <= 0:
            raise ValueError(f"{where}.duration_s = {self.duration_s} must be > 0 for a {self.kind}")

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    def to_dict(self) -> dict[str, Any]:
        d = {"kind": self.kind, "start_s": self.start_s, "duration_s": self.duration_s}
        d.update({f: getattr(self, f) for f in SEGMENT_FIELDS[self.kind]})
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "segment") -> "Segment":
        if isinstance(d, Segment):
            return d
        _check_keys(where, d, ["kind", "start_s", "duration_s", *_OPTIONAL_SEGMENT_FIELDS])
        for f in ("kind", "start_s", "duration_s"):
            if f not in d:
                raise ValueError(f"{where}: missing field {f!r}")
        obj = cls.__new__(cls)
        for f in dataclasses.fields(cls):
            _set(obj, f.name, d.get(f.name))
        obj.__post_init__(where)
        return obj


@dataclass(frozen=True)
class HingeMoment:
    """Hinge-moment schedule (in.lbf, sign of eq 3.36: a negative HM opposes a positive command).

    HM(t) = -gain_inlbf_per_deg * command(t) + offset_inlbf + gust(t), clipped to +-limit_inlbf,
    with gust(t) = gust_amplitude_inlbf (1 - cos(2 pi (t - gust_start_s) / gust_duration_s)) / 2
    inside the gust window (a discrete "1-cos" gust). A positive gain opposes the command (the
    thesis's opposing load), a negative one aids it. The default limit is 50 % of 23,200 in.lbf,
    the load of the thesis's step tests (4.1.1).
    """

    gain_inlbf_per_deg: float = 0.0
    offset_inlbf: float = 0.0
    gust_amplitude_inlbf: float = 0.0
    gust_start_s: float = 0.0
    gust_duration_s: float = 0.0
    limit_inlbf: float = DEFAULT_HM_LIMIT_INLBF

    def __post_init__(self, where: str = "hinge_moment"):
        lim = _number(f"{where}.limit_inlbf", self.limit_inlbf, 0.0, MAX_HINGE_MOMENT_INLBF, lo_open=True)
        _set(self, "limit_inlbf", lim)
        _set(self, "gain_inlbf_per_deg", _number(f"{where}.gain_inlbf_per_deg", self.gain_inlbf_per_deg,
                                                 -MAX_HINGE_MOMENT_INLBF, MAX_HINGE_MOMENT_INLBF))
        _set(self, "offset_inlbf", _number(f"{where}.offset_inlbf", self.offset_inlbf, -lim, lim))
        _set(self, "gust_amplitude_inlbf", _number(f"{where}.gust_amplitude_inlbf", self.gust_amplitude_inlbf,
                                                   -lim, lim))
        _set(self, "gust_start_s", _number(f"{where}.gust_start_s", self.gust_start_s, 0.0))
        _set(self, "gust_duration_s", _number(f"{where}.gust_duration_s", self.gust_duration_s, 0.0))

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "hinge_moment") -> "HingeMoment":
        if isinstance(d, HingeMoment):
            return d
        names = [f.name for f in dataclasses.fields(cls)]
        _check_keys(where, d, names)
        obj = cls.__new__(cls)
        for f in dataclasses.fields(cls):
            _set(obj, f.name, d.get(f.name, f.default))
        obj.__post_init__(where)
        return obj

    def evaluate_inlbf(self, time_s: np.ndarray, command_deg: np.ndarray) -> np.ndarray:
        hm = -self.gain_inlbf_per_deg * command_deg + self.offset_inlbf
        if self.gust_duration_s > 0 and self.gust_amplitude_inlbf != 0:
            tau = time_s - self.gust_start_s
            inside = (tau >= 0) & (tau <= self.gust_duration_s)
            hm = hm + np.where(inside, 0.5 * self.gust_amplitude_inlbf
                               * (1.0 - np.cos(2 * np.pi * tau / self.gust_duration_s)), 0.0)
        return np.clip(hm, -self.limit_inlbf, self.limit_inlbf)


@dataclass(frozen=True)
class SensorNoise:
    """Measurement noise (std devs) and quantisation (quanta) of the observed signals; 0 = off.

    Defaults, a 12-14 bit ADC over each sensor's range: LVDT over +-2 in (the -1.5..+2 in stroke)
    at 14 bit, quantum 4/2^14 = 2.44e-4 in, noise 1e-4 in (0.4 LSB); pressure transducers over
    0..5000 psi at 12 bit, quantum 1.22 psi, noise 1.5 psi (0.03 % FS); servo-current sense over
    +-10 mA, noise 5e-3 mA (about 1 LSB of 12 bit). The plant itself is noise-free: an
    environment applies these to what it observes (hydro_env/observe.py draws them from a counter-based
    generator keyed by the scenario seed; :meth:`apply` with ``Scenario.noise_rng()`` is the same model
    for offline use).
    """

    lvdt_noise_in: float = 1.0e-4
    lvdt_quantum_in: float = 4.0 / 2 ** 14
    pressure_noise_psi: float = 1.5
    pressure_quantum_psi: float = 5000.0 / 2 ** 12
    current_noise_ma: float = 5.0e-3

    def __post_init__(self, where: str = "noise"):
        for f in dataclasses.fields(self):
            _set(self, f.name, _number(f"{where}.{f.name}", getattr(self, f.name), 0.0))

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "noise") -> "SensorNoise":
        if isinstance(d, SensorNoise):
            return d
        _check_keys(where, d, [f.name for f in dataclasses.fields(cls)])
        obj = cls.__new__(cls)
        for f in dataclasses.fields(cls):
            _set(obj, f.name, d.get(f.name, f.default))
        obj.__post_init__(where)
        return obj

    def apply(self, sensor: str, values, rng: np.random.Generator) -> np.ndarray:
        """``values`` + Gaussian noise, then rounded to the quantum; sensor: lvdt | pressure | current."""
        std, q = {"lvdt": (self.lvdt_noise_in, self.lvdt_quantum_in),
                  "pressure": (self.pressure_noise_psi, self.pressure_quantum_psi),
                  "current": (self.current_noise_ma, 0.0)}.get(sensor, (None, None))
        if std is None:
            raise ValueError(f"sensor = {sensor!r} is not allowed; allowed: ['lvdt', 'pressure', 'current']")
        x = np.asarray(values, dtype=np.float64)
        if std > 0:
            x = x + rng.normal(0.0, std, x.shape)
        if q > 0:
            x = q * np.round(x / q)
        return x


def _omf_dict(d, duration_s: float, where: str = "omf") -> FrozenDict | None:
    if d is None:
        return None
    if isinstance(d, OMF):
        d = dataclasses.asdict(d)
    names = [f.name for f in dataclasses.fields(OMF)]
    _check_keys(where, d, names)
    for f in names:
        if f not in d and f != "phase_rad":
            raise ValueError(f"{where}: missing field {f!r} (fields: {names})")
    kind = _choice_of(f"{where}.kind", d["kind"], OMF_KINDS)
    out = {
        "kind": kind,
        "lane": _integer(f"{where}.lane", d["lane"], 1, 2),
        "onset_s": _number(f"{where}.onset_s", d["onset_s"], 0.0, duration_s),
        "frequency_hz": _number(f"{where}.frequency_hz", d["frequency_hz"], 0.0, MAX_OMF_FREQUENCY_HZ, lo_open=True),
        "amplitude": _number(f"{where}.amplitude ({'mA' if kind.startswith('electrical') else 'in'})",
                             d["amplitude"], 0.0, MAX_OMF_AMPLITUDE[kind]),
        "waveform": _choice_of(f"{where}.waveform", d["waveform"], WAVEFORMS),
        "phase_rad": _number(f"{where}.phase_rad", d.get("phase_rad", 0.0), -2 * math.pi, 2 * math.pi),
    }
    return FrozenDict(out)


# ---------------------------------------------------------------------------------------------- Scenario
_SCENARIO_FIELDS = ("seed", "duration_s", "command", "hinge_moment", "tolerances", "noise", "omf")


@dataclass(frozen=True)
class Scenario:
    """One flight as data. ``omf`` None = healthy. See the module docstring and docs in the fields."""

    seed: int = 0
    duration_s: float = 10.0
    command: tuple[Segment, ...] = ()
    hinge_moment: HingeMoment = field(default_factory=HingeMoment)
    tolerances: Mapping[str, tuple[float, float]] = field(default_factory=FrozenDict)
    noise: SensorNoise = field(default_factory=SensorNoise)
    omf: Mapping[str, Any] | None = None

    def __post_init__(self):
        _set(self, "seed", _integer("seed", self.seed, 0, 2 ** 63 - 1))
        dur = _number("duration_s", self.duration_s, 0.0, MAX_DURATION_S, lo_open=True)
        _set(self, "duration_s", dur)
        if isinstance(self.command, (str, bytes, Mapping)) or not isinstance(self.command, Sequence):
            raise ValueError(f"command must be a sequence of segments (kinds {list(SEGMENT_KINDS)}), "
                             f"got {type(self.command).__name__}")
        segs = tuple(Segment.from_dict(dataclasses.asdict(s) if isinstance(s, Segment) else s, f"command[{i}]")
                     for i, s in enumerate(self.command))
        _set(self, "command", segs)
        self._check_command()
        hm = self.hinge_moment
        hm = HingeMoment.from_dict(dataclasses.asdict(hm) if isinstance(hm, HingeMoment) else hm)
        if hm.gust_start_s + hm.gust_duration_s > dur + _EPS_S:
            raise ValueError(f"hinge_moment: the gust window [{hm.gust_start_s}, "
                             f"{hm.gust_start_s + hm.gust_duration_s}] s must lie within [0, duration_s = {dur}]")
        _set(self, "hinge_moment", hm)
        _set(self, "tolerances", self._check_tolerances(self.tolerances))
        nz = self.noise
        _set(self, "noise", SensorNoise.from_dict(dataclasses.asdict(nz) if isinstance(nz, SensorNoise) else nz))
        _set(self, "omf", _omf_dict(self.omf, dur))

    def _check_command(self):
        level, prev_end = 0.0, 0.0
        for i, s in enumerate(self.command):
            w = f"command[{i}]"
            if s.start_s < prev_end - _EPS_S:
                raise ValueError(f"{w}.start_s = {s.start_s} overlaps the previous segment: segments must be in "
                                 f"time order, each starting at or after {prev_end} s")
            if s.end_s > self.duration_s + _EPS_S:
                raise ValueError(f"{w}: the segment [{s.start_s}, {s.end_s}] s must lie within "
                                 f"[0, duration_s = {self.duration_s}]")
            if s.kind == "ramp":
                delta = abs(s.level_deg - level)
                if delta > 0 and (s.duration_s <= 0 or delta / s.duration_s > RATE_LIMIT_DEG_S * (1 + 1e-9)):
                    rate = math.inf if s.duration_s <= 0 else delta / s.duration_s
                    raise ValueError(f"{w}: ramp rate {rate:.6g} deg/s from {level} to {s.level_deg} deg is outside "
                                     f"the allowed range [0, {RATE_LIMIT_DEG_S}] deg/s (3.2.1.3.1)")
            if s.kind in ("step", "ramp"):
                level = s.level_deg
            if s.kind in ("doublet", "sine_sweep"):
                for v in (level - abs(s.amplitude_deg), level + abs(s.amplitude_deg)):
                    if not COMMAND_MIN_DEG <= v <= COMMAND_MAX_DEG:
                        raise ValueError(f"{w}.amplitude_deg = {s.amplitude_deg} around the level {level} deg "
                                         f"reaches {v} deg, outside the allowed range "
                                         f"[{COMMAND_MIN_DEG}, {COMMAND_MAX_DEG}] deg")
            prev_end = s.end_s

    @staticmethod
    def _check_tolerances(tol) -> FrozenDict:
        _check_keys("tolerances", tol, TOLERANCE_NAMES)
        out = {}
        for name in TOLERANCE_NAMES:  # fixed order
            if name not in tol:
                continue
            out[name] = _pair(f"tolerances[{name!r}]", tol[name], 0.0, ordered=False,
                              lo_open=name not in _TOLERANCE_MAY_BE_ZERO, what="actuator 1, actuator 2")
        return FrozenDict(out)

    def __hash__(self):
        return hash(self.to_json())

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "duration_s": self.duration_s,
            "command": [s.to_dict() for s in self.command],
            "hinge_moment": self.hinge_moment.to_dict(),
            "tolerances": {k: list(v) for k, v in self.tolerances.items()},
            "noise": self.noise.to_dict(),
            "omf": None if self.omf is None else dict(self.omf),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Scenario":
        _check_keys("scenario", d, _SCENARIO_FIELDS)
        kw = dict(d)
        if "command" in kw:
            cmd = kw["command"]
            if isinstance(cmd, (str, bytes, Mapping)) or not isinstance(cmd, Sequence):
                raise ValueError(f"command must be a list of segments (kinds {list(SEGMENT_KINDS)}), "
                                 f"got {type(cmd).__name__}")
            kw["command"] = tuple(Segment.from_dict(s, f"command[{i}]") for i, s in enumerate(cmd))
        return cls(**kw)

    def to_json(self, **kw) -> str:
        kw.setdefault("sort_keys", True)
        return json.dumps(self.to_dict(), allow_nan=False, **kw)

    @classmethod
    def from_json(cls, s: str) -> "Scenario":
        return cls.from_dict(json.loads(s))

    def fingerprint(self) -> str:
        """sha256 of the canonical JSON: names a scenario in a fixed suite."""
        return hashlib.sha256(self.to_json().encode()).hexdigest()

    # ------------------------------------------------------------------ arrays
    @property
    def healthy(self) -> bool:
        return self.omf is None

    def n_frames(self, frame_period_s: float = FRAME_PERIOD_S) -> int:
        """Computer frames in the flight (rounded as simulate() rounds)."""
        ts = _number("frame_period_s", frame_period_s, 0.0, lo_open=True)
        return int(round(self.duration_s / ts))

    def time_s(self, frame_period_s: float = FRAME_PERIOD_S) -> np.ndarray:
        return np.arange(self.n_frames(frame_period_s)) * frame_period_s

    def command_deg(self, frame_period_s: float = FRAME_PERIOD_S, rate_limited: bool = True) -> np.ndarray:
        """Surface command, one value per frame, within [-25, +15] deg. ``rate_limited``: after the
        flight computer's 40 deg/s limiter (3.2.1.3.1) starting from 0 deg, so steps and doublets
        arrive as 40 deg/s ramps and the plant's own limiter leaves the array unchanged."""
        n = self.n_frames(frame_period_s)
        ts = frame_period_s
        t = np.arange(n) * ts
        cmd = np.empty(n)
        level, k = 0.0, 0

        def frame(time_s):
            return min(n, max(0, math.ceil(time_s / ts - 1e-6)))

        for s in self.command:
            k0, k1 = frame(s.start_s), frame(s.end_s)
            cmd[k:k0] = level
            tau = t[k0:k1] - s.start_s
            if s.kind == "hold":
                cmd[k0:k1] = level
            elif s.kind == "step":
                level = s.level_deg
                cmd[k0:k1] = level
            elif s.kind == "ramp":
                frac = tau / s.duration_s if s.duration_s > 0 else np.ones_like(tau)
                cmd[k0:k1] = level + (s.level_deg - level) * frac
                level = s.level_deg
            elif s.kind == "doublet":
                cmd[k0:k1] = level + np.where(tau < 0.5 * s.duration_s, s.amplitude_deg, -s.amplitude_deg)
            else:  # sine_sweep
                f0, f1, T = s.f0_hz, s.f1_hz, s.duration_s
                if s.sweep == "log" and f1 != f0:
                    phase = 2 * np.pi * f0 * T / math.log(f1 / f0) * ((f1 / f0) ** (tau / T) - 1.0)
                else:
                    phase = 2 * np.pi * (f0 * tau + 0.5 * (f1 - f0) * tau ** 2 / T)
                cmd[k0:k1] = level + s.amplitude_deg * np.sin(phase)
            k = max(k, k1)
        cmd[k:] = level
        cmd = np.clip(cmd, COMMAND_MIN_DEG, COMMAND_MAX_DEG)
        if rate_limited:
            step = RATE_LIMIT_DEG_S * ts
            y = 0.0
            out = cmd.tolist()
            for i, x in enumerate(out):
                dx = x - y
                y = y + (step if dx > step else -step if dx < -step else dx)
                out[i] = y
            cmd = np.array(out)
        return cmd

    def hinge_moment_inlbf(self, frame_period_s: float = FRAME_PERIOD_S) -> np.ndarray:
        """Hinge moment per frame (in.lbf, eq 3.36 sign), from the rate-limited command."""
        return self.hinge_moment.evaluate_inlbf(self.time_s(frame_period_s), self.command_deg(frame_period_s))

    def parameter_values(self, base: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """``base`` (default hydro_env.params.calibrated()) with the tolerance values applied; chamber
        volumes recomputed from the areas (hydro_env.params.with_neutral_chamber_volumes, as ff_gen.m
        does). Validated."""
        q = dict(calibrated() if base is None else base)
        for name, pair in self.tolerances.items():
            q[name] = tuple(pair)
        if "piston_area_in2" in self.tolerances:
            with_neutral_chamber_volumes(q)
        PlantParameters(q)  # raises ValueError naming the parameter
        return q

    def plant_parameters(self, base: Mapping[str, Any] | None = None) -> PlantParameters:
        return PlantParameters(self.parameter_values(base))

    def omf_object(self) -> OMF | None:
        return None if self.omf is None else OMF(**self.omf)

    def failures(self) -> tuple[OMF, ...]:
        """For simulate(failures=...)."""
        return () if self.omf is None else (self.omf_object(),)

    def noise_rng(self) -> np.random.Generator:
        """The sensor-noise stream of this scenario (independent of the generator's draws)."""
        return np.random.default_rng([self.seed, 1000])


def as_scenario(x: Scenario | Mapping[str, Any] | str) -> Scenario:
    """A Scenario from a Scenario, its dict or its JSON (e.g. env.reset(options={"scenario": x}))."""
    if isinstance(x, Scenario):
        return x
    if isinstance(x, str):
        return Scenario.from_json(x)
    if isinstance(x, Mapping):
        return Scenario.from_dict(x)
    raise ValueError(f"scenario must be one of the allowed types [Scenario, dict, JSON str], got {type(x).__name__}")


# ---------------------------------------------------------------------------------------------- generator
_STREAM_HEALTH, _STREAM_COMMAND, _STREAM_HM, _STREAM_TOL, _STREAM_OMF = range(5)


@dataclass(frozen=True)
class ScenarioGenerator:
    """Generator settings; :meth:`sample` draws a Scenario from a seed.

    Defaults and why:
    * healthy_fraction 0.5: balanced healthy / OMF classes for a monitor.
    * OMF kinds equally weighted (the four solid/liquid electrical/LVDT classes and the feedback
      spring rupture of thesis 4.3), lane 1 or 2 equally, onset uniform in 10..60 % of the flight
      (healthy data before it, time to react after it).
    * frequency log-uniform 0.1..100 Hz (the thesis's sweep range, 4.3.1).
    * amplitudes log-uniform per kind: electrical solid 8..100 mA (from the 8 mA current limit up
      to the thesis's 100 mA square wave through it), electrical liquid 0.25..8 mA (from about
      3 % of full current to full current), LVDT solid 0.005..0.1 in and LVDT liquid 0.002..0.05 in
      (about the backlash, +-0.0043 in, up to a few degrees of surface); a spring rupture has
      none (frequency 1, amplitude 0: unused, the oscillation is self-excited).
    * waveforms square / sine / triangle equally, phase uniform in [0, 2 pi).
    * tolerance_scale 1: each ff_gen.m parameter uniform within +-delta, independently per
      actuator (<= 4, beyond which L0/C/R can open the kinematic triangle).
    * manoeuvres: holds, steps, ramps (<= 20 deg/s), doublets (0.5..5 deg), sine sweeps
      (0.1..5 Hz, amplitude <= 3 deg and below the 40 deg/s rate limit at f1), levels in
      -20..+10 deg (room for doublets inside [-25, 15]), segments 0.5..3 s, back to back.
    * hinge moment: opposing gain 0..600 in.lbf/deg, offset +-1000 in.lbf, a 1-cos gust of up
      to +-3000 in.lbf lasting 0.1..1 s in 30 % of flights, clipped to 50 % of 23,200 in.lbf (4.1.1).
    """

    duration_s: float = 10.0
    healthy_fraction: float = 0.5
    omf_kind_weights: Mapping[str, float] = field(default_factory=lambda: {k: 1.0 for k in OMF_KINDS})
    lanes: tuple[int, ...] = (1, 2)
    onset_fraction_range: tuple[float, float] = (0.1, 0.6)
    frequency_range_hz: tuple[float, float] = (0.1, 100.0)
    amplitude_ranges: Mapping[str, tuple[float, float]] = field(default_factory=lambda: {
        "electrical_solid": (8.0, 100.0), "electrical_liquid": (0.25, 8.0),
        "lvdt_solid": (0.005, 0.1), "lvdt_liquid": (0.002, 0.05)})
    waveform_weights: Mapping[str, float] = field(default_factory=lambda: {w: 1.0 for w in WAVEFORMS})
    tolerance_scale: float = 1.0
    noise: SensorNoise = field(default_factory=SensorNoise)
    manoeuvre_weights: Mapping[str, float] = field(default_factory=lambda: {
        "hold": 1.0, "step": 1.0, "ramp": 1.0, "doublet": 1.0, "sine_sweep": 1.0})
    segment_duration_range_s: tuple[float, float] = (0.5, 3.0)
    level_range_deg: tuple[float, float] = (-20.0, 10.0)
    ramp_rate_max_deg_s: float = 20.0
    doublet_amplitude_range_deg: tuple[float, float] = (0.5, 5.0)
    sweep_frequency_range_hz: tuple[float, float] = (0.1, 5.0)
    sweep_amplitude_range_deg: tuple[float, float] = (0.2, 3.0)
    hm_gain_range_inlbf_per_deg: tuple[float, float] = (0.0, 600.0)
    hm_offset_range_inlbf: tuple[float, float] = (-1000.0, 1000.0)
    gust_probability: float = 0.3
    gust_amplitude_max_inlbf: float = 3000.0
    gust_duration_range_s: tuple[float, float] = (0.1, 1.0)
    hm_limit_inlbf: float = DEFAULT_HM_LIMIT_INLBF

    def __post_init__(self):
        n = "ScenarioGenerator."
        _set(self, "duration_s", _number(n + "duration_s", self.duration_s, 0.0, MAX_DURATION_S, lo_open=True))
        _set(self, "healthy_fraction", _number(n + "healthy_fraction", self.healthy_fraction, 0.0, 1.0))
        _set(self, "omf_kind_weights", _weights(n + "omf_kind_weights", self.omf_kind_weights, OMF_KINDS))
        lanes = self.lanes
        if isinstance(lanes, (str, bytes)) or not isinstance(lanes, Sequence) or not lanes \
                or any(isinstance(x, bool) or x not in (1, 2) for x in lanes):
            raise ValueError(f"{n}lanes = {lanes!r}: a non-empty subset of (1, 2)")
        _set(self, "lanes", tuple(sorted(set(int(x) for x in lanes))))
        _set(self, "onset_fraction_range", _pair(n + "onset_fraction_range", self.onset_fraction_range, 0.0, 1.0))
        f = _pair(n + "frequency_range_hz", self.frequency_range_hz, 0.0, MAX_OMF_FREQUENCY_HZ)
        if f[0] <= 0:
            raise ValueError(f"{n}frequency_range_hz = {f}: must lie within (0, {MAX_OMF_FREQUENCY_HZ}] Hz")
        _set(self, "frequency_range_hz", f)
        amp = self.amplitude_ranges
        kinds = [k for k in OMF_KINDS if k != "spring_rupture"]
        _check_keys(n + "amplitude_ranges", amp, kinds)
        out = {}
        for k in kinds:
            if k not in amp:
                if self.omf_kind_weights.get(k, 0) > 0:
                    raise ValueError(f"{n}amplitude_ranges: missing {k!r} (a positive weight in omf_kind_weights)")
                continue
            lo, hi = _pair(f"{n}amplitude_ranges[{k!r}]", amp[k], 0.0, MAX_OMF_AMPLITUDE[k])
            if lo <= 0:
                raise ValueError(f"{n}amplitude_ranges[{k!r}] = {(lo, hi)}: log-uniform, must lie within "
                                 f"(0, {MAX_OMF_AMPLITUDE[k]}] ({'mA' if k.startswith('electrical') else 'in'})")
            out[k] = (lo, hi)
        _set(self, "amplitude_ranges", FrozenDict(out))
        _set(self, "waveform_weights", _weights(n + "waveform_weights", self.waveform_weights, WAVEFORMS))
        _set(self, "tolerance_scale", _number(n + "tolerance_scale", self.tolerance_scale, 0.0, MAX_TOLERANCE_SCALE))
        nz = self.noise
        _set(self, "noise", SensorNoise.from_dict(dataclasses.asdict(nz) if isinstance(nz, SensorNoise) else nz,
                                                  n + "noise"))
        _set(self, "manoeuvre_weights", _weights(n + "manoeuvre_weights", self.manoeuvre_weights, SEGMENT_KINDS))
        seg = _pair(n + "segment_duration_range_s", self.segment_duration_range_s, 0.0, self.duration_s)
        if seg[0] <= 0:
            raise ValueError(f"{n}segment_duration_range_s = {seg}: must lie within (0, duration_s]")
        _set(self, "segment_duration_range_s", seg)
        _set(self, "level_range_deg", _pair(n + "level_range_deg", self.level_range_deg,
                                            COMMAND_MIN_DEG, COMMAND_MAX_DEG))
        _set(self, "ramp_rate_max_deg_s", _number(n + "ramp_rate_max_deg_s", self.ramp_rate_max_deg_s, 0.0,
                                                  RATE_LIMIT_DEG_S, lo_open=True))
        span = COMMAND_MAX_DEG - COMMAND_MIN_DEG
        _set(self, "doublet_amplitude_range_deg", _pair(n + "doublet_amplitude_range_deg",
                                                        self.doublet_amplitude_range_deg, 0.0, span))
        sw = _pair(n + "sweep_frequency_range_hz", self.sweep_frequency_range_hz, 0.0, MAX_SWEEP_FREQUENCY_HZ)
        if sw[0] <= 0:
            raise ValueError(f"{n}sweep_frequency_range_hz = {sw}: must lie within (0, {MAX_SWEEP_FREQUENCY_HZ}] Hz")
        _set(self, "sweep_frequency_range_hz", sw)
        _set(self, "sweep_amplitude_range_deg", _pair(n + "sweep_amplitude_range_deg", self.sweep_amplitude_range_deg,
                                                      0.0, span))
        lim = _number(n + "hm_limit_inlbf", self.hm_limit_inlbf, 0.0, MAX_HINGE_MOMENT_INLBF, lo_open=True)
        _set(self, "hm_limit_inlbf", lim)
        _set(self, "hm_gain_range_inlbf_per_deg", _pair(n + "hm_gain_range_inlbf_per_deg",
                                                        self.hm_gain_range_inlbf_per_deg,
                                                        -MAX_HINGE_MOMENT_INLBF, MAX_HINGE_MOMENT_INLBF))
        _set(self, "hm_offset_range_inlbf", _pair(n + "hm_offset_range_inlbf", self.hm_offset_range_inlbf, -lim, lim))
        _set(self, "gust_probability", _number(n + "gust_probability", self.gust_probability, 0.0, 1.0))
        _set(self, "gust_amplitude_max_inlbf", _number(n + "gust_amplitude_max_inlbf", self.gust_amplitude_max_inlbf,
                                                       0.0, lim))
        g = _pair(n + "gust_duration_range_s", self.gust_duration_range_s, 0.0, self.duration_s)
        if g[0] <= 0:
            raise ValueError(f"{n}gust_duration_range_s = {g}: must lie within (0, duration_s]")
        _set(self, "gust_duration_range_s", g)

    def __hash__(self):
        return hash(json.dumps(dataclasses.asdict(self), sort_keys=True, default=str))

    # ------------------------------------------------------------------ sampling
    @staticmethod
    def _rng(seed: int, stream: int) -> np.random.Generator:
        return np.random.default_rng([seed, stream])

    def sample(self, seed: int) -> Scenario:
        """The scenario of ``seed`` (an int >= 0): identical for the same settings and seed."""
        seed = _integer("seed", seed, 0, 2 ** 63 - 1)
        healthy = self._rng(seed, _STREAM_HEALTH).random() < self.healthy_fraction
        return Scenario(seed=seed, duration_s=self.duration_s,
                        command=self._sample_command(self._rng(seed, _STREAM_COMMAND)),
                        hinge_moment=self._sample_hinge_moment(self._rng(seed, _STREAM_HM)),
                        tolerances=self._sample_tolerances(self._rng(seed, _STREAM_TOL)),
                        noise=self.noise,
                        omf=None if healthy else self._sample_omf(self._rng(seed, _STREAM_OMF)))

    def suite(self, name_or_seeds: str | Iterable[int], n: int | None = None) -> list[Scenario]:
        """Scenarios for a list of seeds, or for ``n`` seeds derived from a name (sha256 of
        "name/i", 32 bits): ``suite("test", 100)`` is the same fixed suite everywhere."""
        if isinstance(name_or_seeds, str):
            if n is None:
                raise ValueError("suite: n (the number of scenarios, an integer >= 0) is needed with a name")
            n = _integer("n", n, 0, 10 ** 9)
            seeds = [int.from_bytes(hashlib.sha256(f"{name_or_seeds}/{i}".encode()).digest()[:4], "big")
                     for i in range(n)]
        else:
            seeds = list(name_or_seeds)
            if n is not None and n != len(seeds):
                raise ValueError(f"suite: n = {n} but {len(seeds)} seeds were given")
        return [self.sample(s) for s in seeds]

    def _sample_command(self, rng: np.random.Generator) -> tuple[Segment, ...]:
        segs, t, level = [], 0.0, 0.0
        d_lo, d_hi = self.segment_duration_range_s
        lv_lo, lv_hi = self.level_range_deg
        while self.duration_s - t > 1e-6:
            kind = _pick(rng, self.manoeuvre_weights, SEGMENT_KINDS)
            remaining = self.duration_s - t
            dur = float(rng.uniform(d_lo, d_hi))
            if dur >= remaining or remaining - dur < 0.25 * d_lo:  # no sliver at the end
                dur = remaining
            end = self.duration_s if dur == remaining else _t(t + dur)
            dur = _t(end - t)
            if dur <= 0:
                break
            start = t
            if kind == "hold":
                seg = Segment("hold", start, dur)
            elif kind == "step":
                level = _r(rng.uniform(lv_lo, lv_hi))
                seg = Segment("step", start, dur, level_deg=level)
            elif kind == "ramp":
                target = float(rng.uniform(lv_lo, lv_hi))
                max_delta = self.ramp_rate_max_deg_s * dur * (1 - 1e-6)
                new = level + max(-max_delta, min(max_delta, target - level))
                level = min(COMMAND_MAX_DEG, max(COMMAND_MIN_DEG, _r(new)))
                seg = Segment("ramp", start, dur, level_deg=level)
            elif kind == "doublet":
                a_lo, a_hi = self.doublet_amplitude_range_deg
                a = _fit_amplitude(float(rng.uniform(a_lo, a_hi)), level)
                sign = 1.0 if rng.random() < 0.5 else -1.0
                seg = Segment("doublet", start, dur, amplitude_deg=a * sign)
            else:
                f_lo, f_hi = self.sweep_frequency_range_hz
                fa, fb = sorted((_log_uniform(rng, f_lo, f_hi), _log_uniform(rng, f_lo, f_hi)))
                law = "log" if rng.random() < 0.5 else "linear"
                a_lo, a_hi = self.sweep_amplitude_range_deg
                a = min(float(rng.uniform(a_lo, a_hi)), 0.9 * RATE_LIMIT_DEG_S / (2 * math.pi * fb))
                seg = Segment("sine_sweep", start, dur, amplitude_deg=_fit_amplitude(a, level),
                              f0_hz=fa, f1_hz=fb, sweep=law)
            segs.append(seg)
            t = end
        return tuple(segs)

    def _sample_hinge_moment(self, rng: np.random.Generator) -> HingeMoment:
        gain = _r(rng.uniform(*self.hm_gain_range_inlbf_per_deg))
        offset = _r(rng.uniform(*self.hm_offset_range_inlbf))
        u_gust, u_amp, u_dur, u_start = rng.random(4)  # always four draws: a stable stream
        if u_gust < self.gust_probability and self.gust_amplitude_max_inlbf > 0:
            g_lo, g_hi = self.gust_duration_range_s
            dur = _t(g_lo + (g_hi - g_lo) * u_dur)
            start = _t(max(0.0, self.duration_s - dur) * u_start)
            amp = _r(self.gust_amplitude_max_inlbf * (2 * u_amp - 1))
            amp = max(-self.gust_amplitude_max_inlbf, min(self.gust_amplitude_max_inlbf, amp))
        else:
            dur = start = amp = 0.0
        return HingeMoment(gain, offset, amp, start, dur, self.hm_limit_inlbf)

    def tolerance_bounds(self) -> dict[str, tuple[float, float]]:
        """(low, high) of each draw: the thesis value +- (ff_gen.m delta) x tolerance_scale."""
        out = {}
        for name, (how, delta) in TOLERANCE_DELTAS.items():
            x = _NOMINAL[name][0]
            d = delta * self.tolerance_scale * (abs(x) if how == "rel" else 1.0)
            out[name] = (x - d, x + d)
        return out

    def _sample_tolerances(self, rng: np.random.Generator) -> FrozenDict:
        out = {}
        for name, (lo, hi) in self.tolerance_bounds().items():
            u = rng.uniform(-1.0, 1.0, 2)
            mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
            out[name] = tuple(min(hi, max(lo, _r(mid + half * x))) for x in u)
        return FrozenDict(out)

    def _sample_omf(self, rng: np.random.Generator) -> FrozenDict:
        # every draw always made, in this order, whatever the kind
        kind = _pick(rng, self.omf_kind_weights, OMF_KINDS)
        lane = self.lanes[min(len(self.lanes) - 1, int(rng.random() * len(self.lanes)))]
        onset = _t(self.duration_s * rng.uniform(*self.onset_fraction_range))
        freq = _log_uniform(rng, *self.frequency_range_hz)
        u_amp = rng.random()
        waveform = _pick(rng, self.waveform_weights, WAVEFORMS)
        phase = _r(2 * math.pi * rng.random())
        if kind == "spring_rupture":
            freq, amp, waveform, phase = 1.0, 0.0, "square", 0.0
        else:
            lo, hi = self.amplitude_ranges[kind]
            amp = _r(10.0 ** (math.log10(lo) + (math.log10(hi) - math.log10(lo)) * u_amp)) if hi > lo else lo
            amp = min(hi, max(lo, amp))
            freq = min(self.frequency_range_hz[1], max(self.frequency_range_hz[0], freq))
        return FrozenDict({"kind": kind, "lane": lane, "onset_s": min(onset, self.duration_s), "frequency_hz": freq,
                           "amplitude": amp, "waveform": waveform, "phase_rad": phase})
