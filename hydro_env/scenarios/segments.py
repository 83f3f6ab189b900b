"""The parts of a scenario: the surface command (:class:`Segment`), the hinge-moment schedule
(:class:`HingeMoment`) and the sensor noise (:class:`SensorNoise`), each a frozen, validated,
JSON-plain dataclass; the command limits they are checked against."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..checks import Checked
from ..checks import choice as _choice_of
from ..checks import number as _number
from ..params import thesis_nominal

_NOMINAL = thesis_nominal()
COMMAND_MIN_DEG = float(_NOMINAL["command_min_deg"])  # -25 deg (3.2.1.3)
COMMAND_MAX_DEG = float(_NOMINAL["command_max_deg"])  # +15 deg
RATE_LIMIT_DEG_S = float(_NOMINAL["rate_limit_deg_s"])  # 40 deg/s (3.2.1.3.1)
FRAME_PERIOD_S = float(_NOMINAL["frame_period_s"])  # 2 ms computer frame (T_ES)
MAX_HINGE_MOMENT_INLBF = 23200.0  # thesis 4.1.1: the tests load the surface with 50 % of it
DEFAULT_HM_LIMIT_INLBF = 0.5 * MAX_HINGE_MOMENT_INLBF
MAX_SWEEP_FREQUENCY_HZ = 25.0  # command sweeps: far above the loop bandwidth, 20 frames a period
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


def _set(obj, name, value):
    object.__setattr__(obj, name, value)


@dataclass(frozen=True)
class Segment(Checked):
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
    _WHERE = "segment"

    def _check(self, where: str) -> None:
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


@dataclass(frozen=True)
class HingeMoment(Checked):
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
    _WHERE = "hinge_moment"

    def _check(self, where: str) -> None:
        lim = _number(f"{where}.limit_inlbf", self.limit_inlbf, 0.0, MAX_HINGE_MOMENT_INLBF, lo_open=True)
        _set(self, "limit_inlbf", lim)
        _set(self, "gain_inlbf_per_deg", _number(f"{where}.gain_inlbf_per_deg", self.gain_inlbf_per_deg,
                                                 -MAX_HINGE_MOMENT_INLBF, MAX_HINGE_MOMENT_INLBF))
        _set(self, "offset_inlbf", _number(f"{where}.offset_inlbf", self.offset_inlbf, -lim, lim))
        _set(self, "gust_amplitude_inlbf", _number(f"{where}.gust_amplitude_inlbf", self.gust_amplitude_inlbf,
                                                   -lim, lim))
        _set(self, "gust_start_s", _number(f"{where}.gust_start_s", self.gust_start_s, 0.0))
        _set(self, "gust_duration_s", _number(f"{where}.gust_duration_s", self.gust_duration_s, 0.0))

    def evaluate_inlbf(self, time_s: np.ndarray, command_deg: np.ndarray) -> np.ndarray:
        hm = -self.gain_inlbf_per_deg * command_deg + self.offset_inlbf
        if self.gust_duration_s > 0 and self.gust_amplitude_inlbf != 0:
            tau = time_s - self.gust_start_s
            inside = (tau >= 0) & (tau <= self.gust_duration_s)
            hm = hm + np.where(inside, 0.5 * self.gust_amplitude_inlbf
                               * (1.0 - np.cos(2 * np.pi * tau / self.gust_duration_s)), 0.0)
        return np.clip(hm, -self.limit_inlbf, self.limit_inlbf)


@dataclass(frozen=True)
class SensorNoise(Checked):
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
    _WHERE = "noise"

    def _check(self, where: str) -> None:
        for f in dataclasses.fields(self):
            _set(self, f.name, _number(f"{where}.{f.name}", getattr(self, f.name), 0.0))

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
