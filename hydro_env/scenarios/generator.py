"""Seeded scenarios: :class:`ScenarioGenerator` draws a :class:`Scenario` from a seed, one
``numpy.random.default_rng`` stream per part, every drawn float rounded to 10 significant digits."""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Iterable, Mapping, Sequence

import numpy as np

from ..checks import MAX_DURATION_S
from ..checks import known_keys as _check_keys
from ..checks import integer as _integer
from ..checks import number as _number
from ..checks import pair as _pair
from ..params import TOLERANCE_DELTAS, thesis_nominal
from .omf import MAX_OMF_AMPLITUDE, MAX_OMF_FREQUENCY_HZ, OMF, OMF_KINDS, WAVEFORMS
from .scenario import Scenario
from .segments import (COMMAND_MAX_DEG, COMMAND_MIN_DEG, DEFAULT_HM_LIMIT_INLBF, MAX_HINGE_MOMENT_INLBF,
                       MAX_SWEEP_FREQUENCY_HZ, RATE_LIMIT_DEG_S, SEGMENT_KINDS, FrozenDict, HingeMoment, Segment,
                       SensorNoise, _set)

_NOMINAL = thesis_nominal()
# scale above which ff_gen's absolute L0/C/R deltas can open the kinematic triangle (eq 3.8) over the stroke
MAX_TOLERANCE_SCALE = 4.0



def _r(x: float) -> float:
    """10 significant digits: platform ulp differences vanish and JSON stays short."""
    return float(f"{x:.10g}")


def _t(x: float) -> float:
    """Times to the microsecond."""
    return round(float(x), 6) + 0.0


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


_STREAM_HEALTH, _STREAM_COMMAND, _STREAM_HM, _STREAM_TOL, _STREAM_OMF = range(5)


def suite_seeds(name_or_seeds: str | Iterable[int], n: int | None = None) -> list[int]:
    """The seeds of a suite: ``n`` seeds derived from a name (sha256 of "name/i", 32 bits), or the list given."""
    if isinstance(name_or_seeds, str):
        if n is None:
            raise ValueError("suite: n (the number of scenarios, an integer >= 0) is needed with a name")
        n = _integer("n", n, 0, 10 ** 9)
        return [int.from_bytes(hashlib.sha256(f"{name_or_seeds}/{i}".encode()).digest()[:4], "big")
                for i in range(n)]
    seeds = list(name_or_seeds)
    if n is not None and n != len(seeds):
        raise ValueError(f"suite: n = {n} but {len(seeds)} seeds were given")
    return seeds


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
        _set(self, "noise", SensorNoise.from_dict(self.noise, n + "noise"))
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
        return [self.sample(s) for s in suite_seeds(name_or_seeds, n)]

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

    def _sample_omf(self, rng: np.random.Generator) -> OMF:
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
        return OMF(kind, lane, min(onset, self.duration_s), freq, amp, waveform, phase)


_STREAM_MIXTURE = 5


@dataclass(frozen=True)
class ScenarioMixture:
    """Several scenario distributions as one: :meth:`sample` picks a component from the seed (a
    stream of its own, by weight) and draws the component's scenario of that seed. An env takes it
    wherever it takes a :class:`ScenarioGenerator` (``EnvConfig.scenario_generator``), e.g. to train
    over the whole envelope at once. ``generators`` may be given as mappings of their fields (JSON).

    >>> m = ScenarioMixture((ScenarioGenerator(), ScenarioGenerator(tolerance_scale=4.0)), (3.0, 1.0),
    ...                     ("default", "tolerance"))
    >>> m.sample(7) == m.sample(7)
    True
    """

    generators: tuple[ScenarioGenerator, ...]
    weights: tuple[float, ...]
    names: tuple[str, ...] = ()

    def __post_init__(self):
        n = "ScenarioMixture."
        gens = self.generators
        if isinstance(gens, (str, bytes, Mapping)) or not isinstance(gens, Sequence) or not gens:
            raise ValueError(f"{n}generators must be a non-empty sequence of ScenarioGenerator (or mappings of "
                             f"their fields), got {gens!r}")
        out = []
        for i, g in enumerate(gens):
            if isinstance(g, Mapping):
                _check_keys(f"{n}generators[{i}]", g, [f.name for f in dataclasses.fields(ScenarioGenerator)])
                g = ScenarioGenerator(**g)
            if not isinstance(g, ScenarioGenerator):
                raise ValueError(f"{n}generators[{i}] must be a ScenarioGenerator or a mapping of its fields, "
                                 f"got {type(g).__name__}")
            out.append(g)
        _set(self, "generators", tuple(out))
        w = self.weights
        if isinstance(w, (str, bytes)) or not isinstance(w, Sequence) or len(w) != len(out):
            raise ValueError(f"{n}weights must be {len(out)} numbers >= 0 (one per generator), got {w!r}")
        w = tuple(_number(f"{n}weights[{i}]", x, 0.0) for i, x in enumerate(w))
        if not sum(w) > 0:
            raise ValueError(f"{n}weights must not all be zero")
        _set(self, "weights", w)
        names = tuple(self.names)
        if names and (len(names) != len(out) or not all(isinstance(s, str) and s for s in names)):
            raise ValueError(f"{n}names must be empty or {len(out)} non-empty strings, got {self.names!r}")
        _set(self, "names", names)

    def __hash__(self):
        return hash(json.dumps(dataclasses.asdict(self), sort_keys=True, default=str))

    def component(self, seed: int) -> int:
        """The index of the component that draws ``seed``'s scenario."""
        seed = _integer("seed", seed, 0, 2 ** 63 - 1)
        u = np.random.default_rng([seed, _STREAM_MIXTURE]).random() * math.fsum(self.weights)
        acc = 0.0
        for i, w in enumerate(self.weights):
            acc += w
            if u < acc and w > 0:
                return i
        return max(i for i, w in enumerate(self.weights) if w > 0)

    def sample(self, seed: int) -> Scenario:
        """The scenario of ``seed``: the chosen component's scenario of the same seed."""
        return self.generators[self.component(seed)].sample(seed)

    def suite(self, name_or_seeds: str | Iterable[int], n: int | None = None) -> list[Scenario]:
        """As :meth:`ScenarioGenerator.suite`, each seed drawn by its component."""
        return [self.sample(s) for s in suite_seeds(name_or_seeds, n)]
