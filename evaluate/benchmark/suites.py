"""The fixed scenario suites monitors are scored on (``--suite``): identical on every machine, their
hash printed and stored with every result. Tune only on ``dev`` / ``stress_dev`` / ``wide_dev``."""
from __future__ import annotations

import hashlib

from hydro_env.checks import integer as _check_int
from hydro_env.scenarios import Scenario, ScenarioGenerator

from .stress import FAMILY_SUITES, family_scenarios

SUITES = ("smoke", "dev", "test", "large", "stress_dev", "stress", "sweep", "wide_dev", "wide", "stress_b", "wide_b",
          "stress_c", "wide_c", "stress_d", "wide_d", "stress_e", "stress_f", "stress_g",
          "stress_h")
SMOKE_GENERATOR = dict(duration_s=4.0, segment_duration_range_s=(0.3, 1.5))
MAX_SUITE_SCENARIOS = 1_000_000


def suite_scenarios(name: str, n: int | None = None) -> list[Scenario]:
    """The fixed scenario list of a suite: smoke (12 short flights, CI), dev (public, 200), test
    (held-out seeds of the same generator, 200), large (1,000 more held-out seeds of it), stress_dev
    / stress (the envelope families of evaluate/benchmark/stress.py, 850 / 1,700 flights; tune on stress_dev
    only), sweep (frequency x amplitude grid per OMF type), wide (the wide families past the stress
    design, 750 flights, held out; wide_dev: 375 others to tune on), stress_b / wide_b, stress_c / wide_c
    and stress_d / wide_d (second, third and fourth held-out draws of the stress and wide families,
    1,700 / 750), stress_e, stress_f, stress_g and stress_h (fifth to eighth draws of the stress families at 1.5x: 2,550 each). ``n`` (None: the suite's size) takes the first ``n`` of any suite but the sweep."""
    if n is not None:
        if name == "sweep":
            raise ValueError("n (--n) applies to the smoke, dev, test, large, stress and wide suites; the sweep suite is "
                             "a fixed grid")
        n = _check_int("n (--n, number of scenarios)", n, 1, MAX_SUITE_SCENARIOS)
    if name in FAMILY_SUITES:
        out = family_scenarios(name)
        return out[:n] if n else out
    if name == "large":
        return ScenarioGenerator().suite("large", n or 1000)
    if name == "smoke":
        return ScenarioGenerator(**SMOKE_GENERATOR).suite("smoke", n or 12)
    if name == "dev":
        return ScenarioGenerator().suite("dev", n or 200)
    if name == "test":
        return ScenarioGenerator().suite("test", n or 200)
    if name == "sweep":
        return sweep_scenarios()
    raise ValueError(f"unknown suite {name!r}; allowed: {list(SUITES)}")


SWEEP_FREQS_HZ = (0.3, 1.0, 3.0, 10.0, 30.0, 55.0, 80.0)
SWEEP_AMPLITUDES = {"electrical_solid": (100.0,), "electrical_liquid": (1.0, 4.0, 8.0),
                    "lvdt_solid": (0.01, 0.05, 0.2), "lvdt_liquid": (0.01, 0.05, 0.2)}
# small liquid currents (a failing valve, not damaging), appended after the spring rupture so that the
# rows above keep their seeds: the smallest liquid current a monitor detects
SWEEP_SMALL_LIQUID_MA = (0.1, 0.2, 0.3, 0.5)


def sweep_scenarios() -> list[Scenario]:
    """A frequency x amplitude grid per OMF type on lane 1 (onset 2 s, 10 s flights, command hold 0,
    default noise, no tolerances), plus one spring rupture: the thesis's sweep, for monitors."""
    out = []
    k = 0
    for kind, amps in SWEEP_AMPLITUDES.items():
        for amp in amps:
            for f in SWEEP_FREQS_HZ:
                out.append(Scenario.from_dict({"seed": 10_000 + k, "duration_s": 10.0, "omf": {
                    "kind": kind, "lane": 1, "onset_s": 2.0, "frequency_hz": f, "amplitude": amp,
                    "waveform": "square" if kind == "electrical_solid" else "sine", "phase_rad": 0.0}}))
                k += 1
    out.append(Scenario.from_dict({"seed": 10_000 + k, "duration_s": 10.0, "omf": {
        "kind": "spring_rupture", "lane": 1, "onset_s": 2.0, "frequency_hz": 1.0, "amplitude": 0.0,
        "waveform": "square", "phase_rad": 0.0}}))
    k += 1
    for amp in SWEEP_SMALL_LIQUID_MA:
        for f in SWEEP_FREQS_HZ:
            out.append(Scenario.from_dict({"seed": 10_000 + k, "duration_s": 10.0, "omf": {
                "kind": "electrical_liquid", "lane": 1, "onset_s": 2.0, "frequency_hz": f, "amplitude": amp,
                "waveform": "sine", "phase_rad": 0.0}}))
            k += 1
    return out


def suite_hash(scenarios: list[Scenario]) -> str:
    h = hashlib.sha256()
    for s in scenarios:
        h.update(s.to_json().encode())
    return h.hexdigest()[:16]
