"""Stress suites: the flight envelope beyond the default generator, family by family.

The default generator (``ScenarioGenerator()``, suites ``dev`` / ``test`` / ``large``) flies gentle
manoeuvres at default tolerances and noise. A monitor that is to be trusted must also hold on the
edges of the envelope, so the stress suites are built from named *families*, each a
``ScenarioGenerator`` that pushes one corner (all values within the generator's own checked limits):

=================  ==========================================================================
family             what it pushes
=================  ==========================================================================
rate_limit         short segments (0.3-1.2 s), steps across the whole -25..+15 deg range,
                   doublets of 2-10 deg and ramps up to the 40 deg/s rate limit, sweeps to 8 Hz
high_load          opposing hinge-moment gain up to 1200 in.lbf/deg, offsets +-5000 in.lbf, a
                   1-cos gust of up to +-8000 in.lbf in every flight (clipped at 11,600 in.lbf)
tolerance_noise    ff_gen.m tolerances at 4x their deltas (the generator's maximum) and sensor
                   noise 3x the defaults (LVDT 3e-4 in, pressure 4.5 psi, current 0.015 mA)
extreme            all three of the above at once
small_liquid       electrical liquid OMFs of 0.25-2 mA only (not damaging: a failing valve's sign)
hf_solid           electrical and LVDT solid OMFs of 30-250 Hz (up to the frame's Nyquist)
spring_manoeuvre   feedback-spring ruptures during steps and doublets of the rate_limit family
=================  ==========================================================================

The first four families are 75 % healthy flights (false passivations are measured on them), the
last three are OMF flights only. Onsets fall uniformly in 10-60 % of the flight, so with the
short segments most of them land inside a manoeuvre. ``stress`` (1,700 flights: 1,078 healthy)
is for reporting only; ``stress_dev`` (the same families, other seeds, half the size) is what
decision rules may be tuned on.

The *wide* families go past the stress design, to the generator's own checked limits where it has
them, so that training data can cover corners that no suite here was designed around (a held-out
evaluation may push further than ``stress`` does):

=================  ==========================================================================
family             what it pushes (beyond the stress family of the same stem)
=================  ==========================================================================
rate_limit_wide    segments of 0.2-0.8 s, doublets of 2-20 deg, sweeps to 15 Hz of up to 6 deg
high_load_wide     hinge-moment limit at the full 23,200 in.lbf, gain up to 2500 in.lbf/deg,
                   offsets +-10,000 in.lbf, gusts of up to +-16,000 in.lbf lasting 0.05-1.5 s
noise_wide         tolerances 4x and sensor noise 5x the defaults, LVDT and pressure quanta 2x
extreme_wide       all three of the above at once
extreme_omf        the ``extreme`` family with 80 % OMF flights (damaging OMFs in the worst corner)
spring_wide        spring ruptures during the manoeuvres of ``extreme_wide``
=================  ==========================================================================

``train.detector.training_mixture("wide")`` flies them (seeds ``train/<family>/i``); the held-out
suite ``wide`` (seeds ``wide/<family>/i``, half the training count of each family: 750 flights)
measures a monitor there, and ``wide_dev`` (seeds ``wide_dev/<family>/i``, a quarter: 375 flights)
is the one of them decision rules may be tuned on.
"""
from __future__ import annotations

import dataclasses

from hydro_env.scenarios import Scenario, ScenarioGenerator, SensorNoise

_NOISE_X3 = SensorNoise(lvdt_noise_in=3.0e-4, pressure_noise_psi=4.5, current_noise_ma=0.015)

_RATE_LIMIT = dict(segment_duration_range_s=(0.3, 1.2), level_range_deg=(-25.0, 15.0), ramp_rate_max_deg_s=40.0,
                   doublet_amplitude_range_deg=(2.0, 10.0), sweep_frequency_range_hz=(0.2, 8.0),
                   sweep_amplitude_range_deg=(0.5, 3.0),
                   manoeuvre_weights={"hold": 0.3, "step": 2.0, "ramp": 1.0, "doublet": 2.0, "sine_sweep": 1.0})
_HIGH_LOAD = dict(hm_gain_range_inlbf_per_deg=(0.0, 1200.0), hm_offset_range_inlbf=(-5000.0, 5000.0),
                  gust_probability=1.0, gust_amplitude_max_inlbf=8000.0, gust_duration_range_s=(0.1, 1.0))
_TOL_NOISE = dict(tolerance_scale=4.0, noise=_NOISE_X3)

# family -> (generator settings, share of healthy flights, flights in `stress`)
STRESS_FAMILIES: dict[str, tuple[dict, float, int]] = {
    "rate_limit": (_RATE_LIMIT, 0.75, 350),
    "high_load": (_HIGH_LOAD, 0.75, 350),
    "tolerance_noise": (_TOL_NOISE, 0.75, 350),
    "extreme": ({**_RATE_LIMIT, **_HIGH_LOAD, **_TOL_NOISE}, 0.75, 350),
    "small_liquid": (dict(omf_kind_weights={"electrical_liquid": 1.0},
                          amplitude_ranges={"electrical_liquid": (0.25, 2.0)}), 0.0, 100),
    "hf_solid": (dict(omf_kind_weights={"electrical_solid": 1.0, "lvdt_solid": 1.0},
                      amplitude_ranges={"electrical_solid": (8.0, 100.0), "lvdt_solid": (0.005, 0.1)},
                      frequency_range_hz=(30.0, 250.0)), 0.0, 100),
    "spring_manoeuvre": ({**_RATE_LIMIT, "omf_kind_weights": {"spring_rupture": 1.0}, "amplitude_ranges": {},
                          "manoeuvre_weights": {"hold": 0.2, "step": 2.0, "ramp": 0.5, "doublet": 2.0,
                                                "sine_sweep": 0.3}}, 0.0, 100),
}

_NOISE_X5 = SensorNoise(lvdt_noise_in=5.0e-4, lvdt_quantum_in=8.0 / 2 ** 14, pressure_noise_psi=7.5,
                        pressure_quantum_psi=10000.0 / 2 ** 12, current_noise_ma=0.025)
_RATE_LIMIT_WIDE = {**_RATE_LIMIT, "segment_duration_range_s": (0.2, 0.8), "doublet_amplitude_range_deg": (2.0, 20.0),
                    "sweep_frequency_range_hz": (0.2, 15.0), "sweep_amplitude_range_deg": (0.5, 6.0),
                    "manoeuvre_weights": {"hold": 0.2, "step": 2.0, "ramp": 1.0, "doublet": 2.0, "sine_sweep": 2.0}}
_HIGH_LOAD_WIDE = dict(hm_limit_inlbf=23200.0, hm_gain_range_inlbf_per_deg=(0.0, 2500.0),
                       hm_offset_range_inlbf=(-10000.0, 10000.0), gust_probability=1.0,
                       gust_amplitude_max_inlbf=16000.0, gust_duration_range_s=(0.05, 1.5))
_NOISE_WIDE = dict(tolerance_scale=4.0, noise=_NOISE_X5)

# family -> (generator settings, share of healthy flights, flights in a training mixture)
WIDE_FAMILIES: dict[str, tuple[dict, float, int]] = {
    "rate_limit_wide": (_RATE_LIMIT_WIDE, 0.75, 300),
    "high_load_wide": (_HIGH_LOAD_WIDE, 0.75, 300),
    "noise_wide": (_NOISE_WIDE, 0.75, 300),
    "extreme_wide": ({**_RATE_LIMIT_WIDE, **_HIGH_LOAD_WIDE, **_NOISE_WIDE}, 0.75, 300),
    "extreme_omf": ({**_RATE_LIMIT, **_HIGH_LOAD, **_TOL_NOISE}, 0.2, 200),
    "spring_wide": ({**_RATE_LIMIT_WIDE, **_HIGH_LOAD_WIDE, **_NOISE_WIDE, "omf_kind_weights": {"spring_rupture": 1.0},
                     "amplitude_ranges": {}}, 0.0, 100),
}


def family_generator(family: str, **overrides) -> ScenarioGenerator:
    """The ScenarioGenerator of a stress or wide family (``overrides`` replace its settings)."""
    table = STRESS_FAMILIES if family in STRESS_FAMILIES else WIDE_FAMILIES
    if family not in table:
        raise ValueError(f"unknown stress family {family!r}; allowed: {list(STRESS_FAMILIES) + list(WIDE_FAMILIES)}")
    settings, healthy, _n = table[family]
    return ScenarioGenerator(**{"healthy_fraction": healthy, **settings, **overrides})


# the suites built from families: suite -> (family table, share of each family's flights). stress_b and
# wide_b are second held-out draws of the same families (seeds of their own), added after stress and
# wide had been flown and looked at: a fresh sample for the next choice to be judged on. stress_c and
# wide_c are third draws, added after the wrong-lane flights of stress, wide, stress_b and wide_b had
# been looked at to design the valve-residual channels (docs/learned_monitors.md). stress_d and wide_d
# are fourth draws, added after stress_c and wide_c had been flown, before any gated hybrid flew.
# stress_e is a fifth draw at 1.5x the size (2,550 flights, about 1,575 healthy), added after stress_d
# had been flown: 1,056 healthy flights with none passivated bound the rate only under 0.36 %, and a
# bound under 0.3 % needs at least 1,277 (Wilson, 95 %), so its size was set by that, before it flew.
# stress_f is a sixth draw of the same size, added after stress_e had been flown, before the
# six-network 18,000-update detector (policies/cnn_omf_six18k) was built or flew anything. stress_g is a
# seventh draw of the same size, added after stress_f had been flown, before anything flew it: a second
# fresh sample for the zero counts that stress_f alone bounds. stress_h is an eighth draw of the same size,
# added after stress_g had been flown, before anything flew it: a third fresh sample for the zero counts
# (false passivations, wrong lanes) and the damaging-by-its-OMF counts, planned in docs/learned_monitors.md
FAMILY_SUITES: dict[str, tuple[dict, float]] = {"stress": (STRESS_FAMILIES, 1.0), "stress_dev": (STRESS_FAMILIES, 0.5),
                                               "wide": (WIDE_FAMILIES, 0.5), "wide_dev": (WIDE_FAMILIES, 0.25),
                                               "stress_b": (STRESS_FAMILIES, 1.0), "wide_b": (WIDE_FAMILIES, 0.5),
                                               "stress_c": (STRESS_FAMILIES, 1.0), "wide_c": (WIDE_FAMILIES, 0.5),
                                               "stress_d": (STRESS_FAMILIES, 1.0), "wide_d": (WIDE_FAMILIES, 0.5),
                                               "stress_e": (STRESS_FAMILIES, 1.5), "stress_f": (STRESS_FAMILIES, 1.5),
                                               "stress_g": (STRESS_FAMILIES, 1.5), "stress_h": (STRESS_FAMILIES, 1.5)}


def family_counts(name: str, scale: float | None = None) -> list[tuple[str, int]]:
    """(family, flights) of the family suite ``name``, in order: ``round(scale * n)`` of each
    family's ``n`` (``scale`` None: the suite's own share)."""
    if name not in FAMILY_SUITES:
        raise ValueError(f"unknown family suite {name!r}; allowed: {list(FAMILY_SUITES)}")
    table, share = FAMILY_SUITES[name]
    s = share if scale is None else scale
    return [(family, int(round(s * n))) for family, (_s, _h, n) in table.items()]


def family_scenarios(name: str, scale: float | None = None) -> list[Scenario]:
    """Every family's flights of the family suite ``name``, family after family, seeds named
    ``"{name}/{family}"`` (``family_counts``): stress, stress_b, stress_c and stress_d 1,700, stress_e, stress_f, stress_g and stress_h 2,550, stress_dev 850, wide,
    wide_b, wide_c and wide_d 750, wide_dev 375."""
    out = []
    for family, n in family_counts(name, scale):
        out.extend(family_generator(family).suite(f"{name}/{family}", n))
    return out


def family_of(scenarios: list[Scenario], name: str = "stress", scale: float | None = None) -> list[str]:
    """The family of each scenario of ``family_scenarios(name, scale)``, in order."""
    fams = [family for family, n in family_counts(name, scale) for _ in range(n)]
    if len(fams) != len(scenarios):
        raise ValueError(f"family_of: {len(scenarios)} scenarios, the suite {name!r} has {len(fams)}")
    return fams


def describe() -> list[dict]:
    """The families as plain rows (for a report)."""
    return [{"family": f, "healthy_fraction": h, "flights": n,
             "settings": {k: (dataclasses.asdict(v) if dataclasses.is_dataclass(v) else v) for k, v in s.items()}}
            for f, (s, h, n) in STRESS_FAMILIES.items()]
