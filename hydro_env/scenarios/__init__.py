"""Seeded, reproducible flight scenarios: explicit, serialisable objects that suites fix and replay.

A :class:`Scenario` is everything one flight needs, as data: the surface command (a tuple of
:class:`Segment`: hold, step, ramp, doublet, sine sweep), the hinge-moment schedule
(:class:`HingeMoment`), per-actuator tolerance values drawn around the thesis set (``ff_gen.m``),
sensor noise and quantisation (:class:`SensorNoise`) and at most one OMF (thesis 4.3), or none for a
healthy flight. It turns into per-frame arrays (:meth:`Scenario.command_deg`,
:meth:`Scenario.hinge_moment_inlbf`) and a parameter set (:meth:`Scenario.parameter_values`); its
``omf`` is an :class:`OMF` (``simulate(failures=scenario.failures())``). It round-trips through JSON
exactly.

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

from .generator import MAX_TOLERANCE_SCALE, ScenarioGenerator, ScenarioMixture
from .omf import MAX_OMF_AMPLITUDE, MAX_OMF_FREQUENCY_HZ, OMF, OMF_KINDS, WAVEFORMS
from .scenario import TOLERANCE_DELTAS, TOLERANCE_NAMES, Scenario, as_scenario
from .segments import (COMMAND_MAX_DEG, COMMAND_MIN_DEG, DEFAULT_HM_LIMIT_INLBF, FRAME_PERIOD_S, MAX_HINGE_MOMENT_INLBF,
                       MAX_SWEEP_FREQUENCY_HZ, RATE_LIMIT_DEG_S, SEGMENT_FIELDS, SEGMENT_KINDS, SWEEP_LAWS, FrozenDict,
                       HingeMoment, Segment, SensorNoise)

__all__ = [
    "Scenario", "ScenarioGenerator", "ScenarioMixture", "as_scenario", "Segment", "HingeMoment", "SensorNoise", "OMF", "FrozenDict",
    "OMF_KINDS", "WAVEFORMS", "MAX_OMF_FREQUENCY_HZ", "MAX_OMF_AMPLITUDE", "TOLERANCE_DELTAS", "TOLERANCE_NAMES",
    "MAX_TOLERANCE_SCALE", "COMMAND_MIN_DEG", "COMMAND_MAX_DEG", "RATE_LIMIT_DEG_S", "FRAME_PERIOD_S",
    "MAX_HINGE_MOMENT_INLBF", "DEFAULT_HM_LIMIT_INLBF", "MAX_SWEEP_FREQUENCY_HZ", "SEGMENT_KINDS", "SEGMENT_FIELDS",
    "SWEEP_LAWS",
]
