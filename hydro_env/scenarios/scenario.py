"""One flight as data: :class:`Scenario` (command, hinge moment, tolerances, sensor noise, at most
one OMF), its checks, per-frame arrays, parameter set and exact JSON round trip."""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

import numpy as np

from ..checks import MAX_DURATION_S, Checked
from ..checks import integer as _integer
from ..checks import known_keys as _check_keys
from ..checks import number as _number
from ..checks import pair as _pair
from ..params import TOLERANCE_DELTAS, PlantParameters, calibrated, with_neutral_chamber_volumes
from .omf import OMF
from .segments import (COMMAND_MAX_DEG, COMMAND_MIN_DEG, FRAME_PERIOD_S, RATE_LIMIT_DEG_S, SEGMENT_KINDS, FrozenDict,
                       HingeMoment, Segment, SensorNoise, _set)

# ff_gen.m's parameters and deltas (hydro_env.params.TOLERANCE_DELTAS): each actuator draws within them
TOLERANCE_NAMES = tuple(TOLERANCE_DELTAS)
_TOLERANCE_MAY_BE_ZERO = ("supply_loss_gain_psi_s_per_in3", "friction_lbf", "piston_damping_lbf_s_per_in",
                          "backlash_rad")
_EPS_S = 1e-9


@dataclass(frozen=True)
class Scenario(Checked):
    """One flight as data (hydro_env.scenarios describes the parts). ``omf`` None = healthy. The
    parts may be given as their dicts (the JSON form); errors name the fields from the top (``seed``,
    ``command[2].level_deg``, ``omf.lane``)."""

    seed: int = 0
    duration_s: float = 10.0
    command: tuple[Segment, ...] = ()
    hinge_moment: HingeMoment = field(default_factory=HingeMoment)
    tolerances: Mapping[str, tuple[float, float]] = field(default_factory=FrozenDict)
    noise: SensorNoise = field(default_factory=SensorNoise)
    omf: OMF | None = None  # an OMF's dict (OMF.to_dict) is taken too

    _WHERE = "scenario"

    def _check(self, where: str) -> None:
        _set(self, "seed", _integer("seed", self.seed, 0, 2 ** 63 - 1))
        dur = _number("duration_s", self.duration_s, 0.0, MAX_DURATION_S, lo_open=True)
        _set(self, "duration_s", dur)
        if isinstance(self.command, (str, bytes, Mapping)) or not isinstance(self.command, Sequence):
            raise ValueError(f"command must be a list of segments (kinds {list(SEGMENT_KINDS)}), "
                             f"got {type(self.command).__name__}")
        _set(self, "command", tuple(Segment.from_dict(s, f"command[{i}]") for i, s in enumerate(self.command)))
        self._check_command()
        hm = HingeMoment.from_dict(self.hinge_moment)
        if hm.gust_start_s + hm.gust_duration_s > dur + _EPS_S:
            raise ValueError(f"hinge_moment: the gust window [{hm.gust_start_s}, "
                             f"{hm.gust_start_s + hm.gust_duration_s}] s must lie within [0, duration_s = {dur}]")
        _set(self, "hinge_moment", hm)
        _set(self, "tolerances", self._check_tolerances(self.tolerances))
        _set(self, "noise", SensorNoise.from_dict(self.noise))
        _set(self, "omf", None if self.omf is None else OMF.from_dict(self.omf, "omf").within(dur, "omf"))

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
            "omf": None if self.omf is None else self.omf.to_dict(),
        }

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

    def healthy_twin(self) -> "Scenario":
        """The same flight without its OMF: seed (hence the sensor-noise draws), rig tolerances,
        command, hinge moments and gusts unchanged. Flown kept, it shows what the loads and the
        rig's force fight spend alone (the benchmark's ``damaging_by_omf``)."""
        return replace(self, omf=None)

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

    def failures(self) -> tuple[OMF, ...]:
        """For simulate(failures=...)."""
        return () if self.omf is None else (self.omf,)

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
