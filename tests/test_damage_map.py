"""Damage map (evaluate/model/damage_map.py, docs/damage_map.md): a few points of the real map, and the
bookkeeping (smallest damaging amplitude, bands) on hand-built inputs."""
import math

import numpy as np
import pytest

from evaluate.model.damage_map import (THESIS_CASE, amplitude_bands, budget_time_s, damage_map,
                                 oscillation_frequency, smallest_damaging, spring_rupture_point)
from evaluate.model.omf_sweeps import allowable_stresses, lug_ratio, omf_rows, run_sweep
from hydro_env import OMF, PlantParameters, calibrated, simulate

VALUES = calibrated()


@pytest.fixture(scope="module")
def small_map():
    cases = (THESIS_CASE, ("electrical_liquid", "sine", "mA", (2.0, 8.0)))
    return damage_map(freqs=[1.0, 100.0], jobs=1, progress=False, cases=cases, spring=False)


def test_lug_ratio_is_omf_rows_measure():
    sweep = run_sweep(VALUES, [1.0, 50.0, 100.0], jobs=1, progress=False)
    np.testing.assert_array_equal(lug_ratio(sweep), omf_rows(sweep)["_lug_ratio"])


def test_thesis_case_damaging_at_1hz_harmless_at_100hz(small_map):
    """Thesis 4.3.1: 100 mA solid square, lug above the allowable at 1 Hz, no load at 100 Hz."""
    r = small_map["cases"]["electrical_solid"]["ratio"][0]
    assert r[0] > 1.2
    assert r[1] < 0.05
    row = small_map["cases"]["electrical_solid"]["rows"][0]
    assert row["damaging"] and row["freq_at_max_hz"] == 1.0
    assert row["bands"] and row["bands"][0][0] == 1.0  # damaging from the first grid point on


def test_liquid_electrical_ratio_grows_with_amplitude(small_map):
    c = small_map["cases"]["electrical_liquid"]
    r2, r8 = c["ratio"][:, 0]  # 1 Hz
    assert 0.0 < r2 < 1.0 < r8
    assert r8 > 3.0 * r2
    a_min = small_map["smallest_damaging"]["electrical_liquid"]["amplitude"]
    assert a_min[0] == 8.0 and math.isnan(a_min[1])  # nothing damaging at 100 Hz
    thr = small_map["smallest_damaging"]["electrical_liquid"]["threshold"][0]
    assert 2.0 < thr < 8.0


def test_smallest_damaging_on_hand_built_ratios():
    amps = [1.0, 2.0, 4.0]
    ratio = np.array([
        # crosses between 1 and 2 | damaging at once | never | no load below | non-monotone | exactly 1
        [0.5, 1.5, 0.1, 0.0, 0.5, 0.2],
        [2.0, 2.0, 0.5, 0.0, 1.2, 1.0],
        [3.0, 3.0, 0.9, 2.0, 0.8, 1.0],
    ])
    a_min, thr = smallest_damaging(amps, ratio)
    np.testing.assert_array_equal(a_min[[0, 1, 3, 4]], [2.0, 1.0, 4.0, 2.0])
    assert math.isnan(a_min[2]) and math.isnan(a_min[5])  # ratio = 1 is not above the allowable
    assert thr[0] == pytest.approx(math.sqrt(2.0))  # log(0.5) .. log(2): half way in log amplitude
    assert thr[4] == pytest.approx(math.exp(math.log(2.0) * (-math.log(0.5)) / (math.log(1.2) - math.log(0.5))))
    assert all(math.isnan(thr[j]) for j in (1, 2, 3, 5))
    with pytest.raises(ValueError):
        smallest_damaging([1.0, 2.0], ratio)
    with pytest.raises(ValueError):
        smallest_damaging([1.0, 4.0, 2.0], ratio)


def test_amplitude_bands_groups_equal_runs():
    f = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    s = [np.nan, 8.0, 8.0, np.nan, 4.0, 8.0]
    assert amplitude_bands(f, s) == [(2.0, 3.0, 8.0), (5.0, 5.0, 4.0), (6.0, 6.0, 8.0)]
    assert amplitude_bands(f, [np.nan] * 6) == []


def test_budget_time_is_one_flight_at_the_allowable():
    """Ratio 1 uses the 10 % budget in exactly one 1-hour flight; ratio 2 in 3600 / 2**4.14 s."""
    f = 2.0
    allow = allowable_stresses([f])[1][0]
    for r in (0.0, 0.5):
        pt = {"freq_hz": f, "lug_stress_ksi": allow / (1.0 - r) ** 0.629, "lug_r": r}
        assert lug_ratio([pt])[0] == pytest.approx(1.0)
        assert budget_time_s(pt) == pytest.approx(3600.0, rel=1e-9)
        pt["lug_stress_ksi"] *= 2.0
        assert budget_time_s(pt) == pytest.approx(3600.0 / 2.0 ** 4.14, rel=1e-9)
    assert budget_time_s({"freq_hz": f, "lug_stress_ksi": 0.0, "lug_r": 0.0}) == math.inf


def test_oscillation_frequency():
    t = np.linspace(0.0, 2.0, 20001)
    assert oscillation_frequency(t, 0.5 + np.sin(2 * np.pi * 7.3 * t + 0.4)) == pytest.approx(7.3, rel=1e-3)
    assert math.isnan(oscillation_frequency(t, np.ones_like(t)))


def test_spring_rupture_is_self_excited():
    p = PlantParameters(VALUES)
    a = simulate(p, 0.0, 0.0, 0.6, decimation=50, failures=[OMF("spring_rupture", 1, 0.0, 1.0, 0.0, "sine")])
    b = simulate(p, 0.0, 0.0, 0.6, decimation=50, failures=[OMF("spring_rupture", 1, 0.0, 13.0, 5.0, "square")])
    np.testing.assert_array_equal(a.table, b.table)  # frequency, amplitude and waveform unused
    sr = spring_rupture_point(VALUES)
    assert sr["oscillates"] and 2.0 < sr["freq_hz"] < 20.0
    assert sr["peak_load_lbf"] > 1000.0
    assert sr["damaging"] == (sr["lug_ratio"] > 1.0)
    assert sr["lug_ratio"] > 1.0  # docs/damage_map.md: damaging at its own frequency
