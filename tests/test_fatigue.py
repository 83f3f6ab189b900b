"""Tests of hydro_env.fatigue: rainflow against ASTM E1049-85 (package `rainflow`), Miner sums,
rupture-point conventions and the thesis 4.3.1 allowable-frequency bands."""

import math
from collections import Counter

import numpy as np
import pytest
import rainflow

from hydro_env import fatigue as fat

ASTM_VECTOR = [-2.0, 1.0, -3.0, 5.0, -1.0, 3.0, -4.0, 4.0, -2.0]


def _sorted_rows(a):
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    return a[np.lexsort((a[:, 1], a[:, 0]))]


def _counts_by_range(full, half):
    c = Counter()
    for r, _ in full:
        c[r] += 1.0
    for r, _ in half:
        c[r] += 0.5
    return c


def _ref_counts_by_range(x):
    # rainflow yields a zero-range half cycle for a constant signal; the online counter ignores
    # repeats, so a constant signal has no cycles at all.
    return Counter({r: c for r, c in rainflow.count_cycles(list(x)) if r > 0})


def _ref_cycles(x):
    cyc = list(rainflow.extract_cycles(list(x)))
    full = [(r, m) for r, m, c, _, _ in cyc if c == 1.0]
    half = [(r, m) for r, m, c, _, _ in cyc if c == 0.5 and r > 0]
    return full, half


# ---- 1. ASTM vector ----------------------------------------------------------------------------
def test_astm_e1049_vector():
    full, half = fat.rainflow_cycles(ASTM_VECTOR)
    got = sorted(_counts_by_range(full, half).items())
    assert got == [(3.0, 0.5), (4.0, 1.5), (6.0, 0.5), (8.0, 1.0), (9.0, 0.5)]
    assert got == rainflow.count_cycles(ASTM_VECTOR)
    # the four-point method closes the 4-range (-1, 3) as the only full cycle before the residue
    np.testing.assert_array_equal(full, [[4.0, 1.0]])


# ---- 2. random signals -------------------------------------------------------------------------
def _random_signal(rng, kind):
    n = int(rng.integers(3, 300))
    if kind == "continuous":            # tie-free values, with repeats and plateaus
        x = rng.normal(size=n) * rng.uniform(0.1, 100.0) + rng.uniform(-50, 50)
        x = np.repeat(x, rng.integers(1, 5, size=n))
        if rng.random() < 0.3:          # long plateaus at start/end
            x = np.concatenate([np.full(rng.integers(1, 10), x[0]), x,
                                np.full(rng.integers(1, 10), x[-1])])
        return x
    # integer-valued: many exact range ties and repeated values
    return rng.integers(-5, 6, size=n).astype(np.float64)


def test_random_signals_full_cycles_equal_astm_tie_free():
    rng = np.random.default_rng(20100401)
    for _ in range(2000):
        x = _random_signal(rng, "continuous")
        full, half = fat.rainflow_cycles(x)
        ref_full, ref_half = _ref_cycles(x)
        assert full.shape[0] == len(ref_full)
        np.testing.assert_allclose(_sorted_rows(full), _sorted_rows(ref_full), rtol=0, atol=1e-12)
        np.testing.assert_allclose(_sorted_rows(half), _sorted_rows(ref_half), rtol=0, atol=1e-12)
        assert _counts_by_range(full, half) == _ref_counts_by_range(x)


def test_random_signals_with_ties_counts_equal_astm():
    """On exact range ties ASTM counts two halves where the four-point method counts one full
    cycle with the same extremes: counts per (range, mean) must still agree."""
    rng = np.random.default_rng(7)
    n_tie_differences = 0
    for _ in range(2000):
        x = _random_signal(rng, "integer")
        full, half = fat.rainflow_cycles(x)
        assert _counts_by_range(full, half) == _ref_counts_by_range(x)
        ref = list(rainflow.extract_cycles(list(x)))
        by_range_mean = Counter()
        for r, m, c, _, _ in ref:
            if r > 0:
                by_range_mean[(r, m)] += c
        mine = Counter()
        for r, m in full:
            mine[(r, m)] += 1.0
        for r, m in half:
            mine[(r, m)] += 0.5
        assert mine == by_range_mean
        n_tie_differences += full.shape[0] != sum(1 for *_, c, _, _ in ref if c == 1.0)
    assert n_tie_differences > 0        # the tie case really occurs in this sample


def test_constant_and_short_signals():
    for x in ([1.0, 1.0, 1.0], [2.0], [0.0, 0.0]):
        full, half = fat.rainflow_cycles(x)
        assert full.shape == (0, 2) and half.shape == (0, 2)
    full, half = fat.rainflow_cycles([0.0, 2.0, 2.0, 2.0, 1.0])
    np.testing.assert_array_equal(half, [[2.0, 1.0], [1.0, 1.5]])


def test_stack_overflow_retires_oldest_as_half_cycles():
    # diverging oscillation: every range is larger than the one before, nothing closes, the
    # residue grows; ASTM counts all of it as half cycles, as does the overflow retirement.
    k = np.arange(200)
    x = (1.0 + k) * (-1.0) ** k
    full, half = fat.rainflow_cycles(x, stack_size=8)
    assert full.shape[0] == 0
    assert _counts_by_range(full, half) == _ref_counts_by_range(x)
    state = fat.rainflow_state_new(8)
    model = fat.damage_model(fat.sn_15_5ph_h1025_unnotched(), fat.point_piston_rod())
    fat.rainflow_push_array(state, x * 1000.0, model)
    assert state[fat.S_N_OVERFLOW] > 0
    assert state[fat.S_LEN] <= 8
    assert state.size == fat.STATE_HEADER + 8


def test_online_push_matches_whole_history_and_rows_are_independent():
    rng = np.random.default_rng(3)
    curve = fat.sn_7050_t74_die_forging_kt3()
    model = fat.damage_model(curve, fat.point_surface_lug())
    loads = rng.normal(size=(3, 5000)) * 3000.0 + 500.0
    states = np.zeros((3, fat.STATE_HEADER + 64))
    closed = np.zeros(3, dtype=np.int64)
    for k in range(loads.shape[1]):            # interleaved, sample by sample
        for i in range(3):
            closed[i] += fat.rainflow_push(states[i], loads[i, k], model)
    for i in range(3):
        st = fat.rainflow_state_new(64)
        n = fat.rainflow_push_array(st, loads[i], model)
        assert n == closed[i] == states[i, fat.S_N_FULL] > 0
        assert st[fat.S_DAMAGE] == states[i, fat.S_DAMAGE] > 0
        np.testing.assert_array_equal(st, states[i])
        # after closure, the damage is the Miner sum over the cycles of the counted lug stress
        fat.rainflow_close_residue(st, model)
        full, half = fat.rainflow_cycles(fat.stress_ksi(fat.point_surface_lug(), loads[i]), 64)
        d = 0.0
        for cycles, count in ((full, 1.0), (half, 0.5)):
            for rng_ksi, mean_ksi in cycles:
                hi, lo = mean_ksi + rng_ksi / 2, mean_ksi - rng_ksi / 2
                d += count * 4.0 / fat.cycles_to_failure(curve, hi, lo / hi)
        assert st[fat.S_DAMAGE] == pytest.approx(d, rel=1e-12)


# ---- 3. constant amplitude Miner sum -----------------------------------------------------------
def _cosine(mean_lbf, amp_lbf, n_cycles, samples_per_cycle=40):
    k = np.arange(n_cycles * samples_per_cycle + 1)
    return mean_lbf + amp_lbf * np.cos(2.0 * np.pi * k / samples_per_cycle)


@pytest.mark.parametrize("point_fn, curve_fn, mean_lbf, amp_lbf", [
    (fat.point_surface_lug, fat.sn_7050_t74_die_forging_kt3, 0.0, 5300.0),    # R = 0
    (fat.point_surface_lug, fat.sn_7050_t74_die_forging_kt3, 3000.0, 1000.0),  # R = 0.5
    (fat.point_surface_lug, fat.sn_7050_t74_die_forging_kt3, 1000.0, 3000.0),  # clipped valleys
    (fat.point_piston_rod, fat.sn_15_5ph_h1025_unnotched, 0.0, 35000.0),     # R = -1
    (fat.point_piston_rod, fat.sn_15_5ph_h1025_unnotched, 5000.0, 30000.0),
])
def test_constant_amplitude_miner_sum(point_fn, curve_fn, mean_lbf, amp_lbf):
    """A cosine starting and ending at a peak has 2n reversal ranges of the full range, so the
    counted damage (full cycles + residue halves) is exactly n * SF / N(S); no start/end halves."""
    point, curve, n = point_fn(), curve_fn(), 137
    model = fat.damage_model(curve, point, scatter_factor=4.0)
    state = fat.rainflow_state_new()
    closed = 0
    for load in _cosine(mean_lbf, amp_lbf, n):
        closed += fat.rainflow_push(state, load, model)
    assert closed == state[fat.S_N_FULL] > 0.8 * n    # damage accrues online, not only at the end
    fat.rainflow_close_residue(state, model)
    smax, r = fat.cycle_stress(point, curve, mean_lbf + amp_lbf, mean_lbf - amp_lbf)
    expected = n * 4.0 / fat.cycles_to_failure(curve, smax, r)
    assert math.isfinite(expected) and expected > 0
    assert state[fat.S_DAMAGE] == pytest.approx(expected, rel=1e-9)
    assert state[fat.S_N_FULL] + 0.5 * state[fat.S_N_HALF] == n


def test_sine_starting_at_zero_has_documented_end_halves():
    point, curve, n = fat.point_surface_lug(), fat.sn_7050_t74_die_forging_kt3(), 50
    model = fat.damage_model(curve, point)
    k = np.arange(n * 40 + 1)
    loads = 2000.0 + 4000.0 * np.sin(2 * np.pi * k / 40)     # 2000 -> ... -> 2000 lbf
    state = fat.rainflow_state_new()
    fat.rainflow_push_array(state, loads, model)
    fat.rainflow_close_residue(state, model)
    def n_of(hi_lbf, lo_lbf):
        return fat.cycles_to_failure(curve, *fat.cycle_stress(point, curve, hi_lbf, lo_lbf))

    # (n - 1/2) full-range cycles + half cycles 2000->6000 and -2000->2000 lbf
    expected = 4.0 * ((n - 0.5) / n_of(6000, -2000) + 0.5 / n_of(6000, 2000)
                      + 0.5 / n_of(2000, -2000))
    assert state[fat.S_DAMAGE] == pytest.approx(expected, rel=1e-9)


def test_scatter_factor_scales_damage():
    lug, c = fat.point_surface_lug(), fat.sn_7050_t74_die_forging_kt3()
    damage = []
    for sf in (4.0, 1.0):
        model = fat.damage_model(c, lug, scatter_factor=sf)
        state = fat.rainflow_state_new()
        fat.rainflow_push_array(state, _cosine(0.0, 3000.0, 30), model)
        fat.rainflow_close_residue(state, model)
        damage.append(state[fat.S_DAMAGE])
    assert damage[0] == pytest.approx(4.0 * damage[1], rel=1e-12)
    assert damage[1] == pytest.approx(30 / fat.cycles_to_failure(c, 15.0, 0.0), rel=1e-9)


# ---- 4. conventions and thesis bands -----------------------------------------------------------
def test_lug_tension_only_hand_cases():
    lug, c = fat.point_surface_lug(), fat.sn_7050_t74_die_forging_kt3()
    assert lug.area_in2 == pytest.approx(0.2)
    assert fat.stress_ksi(lug, 5300.0) == pytest.approx(26.5)
    assert fat.stress_ksi(lug, -5300.0) == 0.0
    np.testing.assert_allclose(fat.stress_ksi(lug, [-100.0, 0.0, 200.0]), [0.0, 0.0, 1.0])
    assert fat.cycle_stress(lug, c, 5300.0, -5300.0) == pytest.approx((26.5, 0.0))
    assert fat.cycle_stress(lug, c, 3000.0, 1000.0) == pytest.approx((15.0, 1.0 / 3.0))
    assert fat.cycle_stress(lug, c, -100.0, -5000.0) == (0.0, 0.0)   # compression only
    # N by hand: log10 N = 10.5 - 4.14 log10(15 (2/3)^0.629)
    n_hand = 10.0 ** (10.5 - 4.14 * math.log10(15.0 * (2.0 / 3.0) ** 0.629))
    assert fat.cycles_to_failure(c, 15.0, 1.0 / 3.0) == pytest.approx(n_hand, rel=1e-12)
    assert fat.cycles_to_failure(c, 0.0, 0.0) == math.inf
    # compression-only loading of the lug does no damage
    model = fat.damage_model(c, lug)
    state = fat.rainflow_state_new()
    fat.rainflow_push_array(state, _cosine(-6000.0, 5000.0, 20), model)
    fat.rainflow_close_residue(state, model)
    assert state[fat.S_DAMAGE] == 0.0


def test_rod_fully_reversed_uses_half_the_curve_stress():
    rod, c = fat.point_piston_rod(), fat.sn_15_5ph_h1025_unnotched()
    assert rod.area_in2 == pytest.approx(0.44)
    assert fat.stress_ksi(rod, -4400.0) == pytest.approx(-10.0)
    assert fat.cycle_stress(rod, c, 4400.0, -4400.0) == pytest.approx((20.0, 0.1))
    assert fat.cycle_stress(rod, c, 2200.0, -4400.0) == pytest.approx((20.0, 0.1))  # peak |S|
    # allowable rod amplitude at N cycles = half the curve's Smax at N
    s_curve = fat.allowable_stress_for_frequency(c, 5.0)
    n_curve = fat.cycles_to_failure(c, s_curve)
    amp_lbf = 0.5 * s_curve * 1e3 * 0.44
    model = fat.damage_model(c, rod)
    state = fat.rainflow_state_new()
    fat.rainflow_push_array(state, _cosine(0.0, amp_lbf, 10), model)
    fat.rainflow_close_residue(state, model)
    assert state[fat.S_DAMAGE] == pytest.approx(10 * 4.0 / n_curve, rel=1e-9)
    # hand value: log10 N = 110.1 - 47.22 log10(150)
    assert fat.cycles_to_failure(c, 150.0) == pytest.approx(
        10.0 ** (110.1 - 47.22 * math.log10(150.0)), rel=1e-12)


def test_endurance_cutoff():
    c = fat.sn_7050_t74_die_forging_kt3(n_cutoff_cycles=1e7)
    s_cut = 10.0 ** ((10.5 - 7.0) / 4.14)
    assert fat.cycles_to_failure(c, s_cut * 1.001, 0.0) < 1e7
    assert fat.cycles_to_failure(c, s_cut * 0.999, 0.0) == math.inf
    assert fat.allowable_frequency(c, s_cut * 0.999, 0.0) == math.inf
    assert fat.allowable_stress_for_frequency(c, 1e6, 0.0) == pytest.approx(s_cut)


@pytest.mark.parametrize("load_lbf, f_thesis_hz", [(5300.0, 0.28), (2100.0, 13.0), (1500.0, 52.0)])
def test_thesis_allowable_frequency_bands(load_lbf, f_thesis_hz):
    lug, c = fat.point_surface_lug(), fat.sn_7050_t74_die_forging_kt3()
    smax, r = fat.cycle_stress(lug, c, load_lbf, -load_lbf)
    f = fat.allowable_frequency(c, smax, r)
    assert f == pytest.approx(f_thesis_hz, rel=0.03)
    assert fat.allowable_stress_for_frequency(c, f, r) == pytest.approx(smax, rel=1e-12)
    # with a mean stress (R = 0.5) the allowable Smax is higher by (1 - R)^-0.629
    s_half = fat.allowable_stress_for_frequency(c, f, 0.5)
    assert s_half == pytest.approx(smax * 0.5 ** -0.629, rel=1e-12)
    assert fat.allowable_frequency(c, s_half, 0.5) == pytest.approx(f, rel=1e-12)
    # a flight of cycling at f_allow uses the whole budget (counter end to end)
    n = 40
    model = fat.damage_model(c, lug)
    state = fat.rainflow_state_new()
    fat.rainflow_push_array(state, _cosine(0.0, load_lbf, n), model)
    fat.rainflow_close_residue(state, model)
    per_flight = fat.budget_used(state[fat.S_DAMAGE]) * (f * fat.FLIGHT_TIME_S) / n
    assert per_flight == pytest.approx(1.0, rel=1e-9)


def test_damage_rate_and_budget():
    lug, c = fat.point_surface_lug(), fat.sn_7050_t74_die_forging_kt3()
    model = fat.damage_model(c, lug)
    f_hz, spc, dt_step = 10.0, 20, 0.01
    loads = _cosine(0.0, 2100.0, 2000, spc)          # 200 s of 10 Hz cycling
    state = fat.rainflow_state_new()
    per_step = int(round(dt_step * f_hz * spc))      # 2 samples per 0.01 s step
    rates = []
    for k in range(0, loads.size - 1, per_step):
        fat.rainflow_push_array(state, loads[k:k + per_step], model)
        rates.append(fat.update_damage_rate(state, dt_step, 5.0))
    smax, r = fat.cycle_stress(lug, c, 2100.0, -2100.0)
    rate_exact = f_hz * 4.0 / fat.cycles_to_failure(c, smax, r)
    assert np.mean(rates[-5000:]) == pytest.approx(rate_exact, rel=0.02)
    assert rates[10] < 0.5 * rate_exact               # it lags (tau = 5 s)
    assert rates[499] == pytest.approx((1 - math.exp(-1)) * rate_exact, rel=0.1)   # at t = tau
    assert np.std(rates[-5000:]) < 0.05 * rate_exact   # smoothed: small ripple
    # 2100 lbf at 10 Hz is under the 13 Hz allowable: a flight would use ~10/13 of the budget
    proj = fat.projected_budget_used(rate_exact)
    assert proj == pytest.approx(f_hz / fat.allowable_frequency(c, smax, r), rel=1e-12)
    assert 0.7 < proj < 0.8
    assert fat.budget_used(0.05) == pytest.approx(0.5)
    assert fat.budget_used(0.05, budget=0.5) == pytest.approx(0.1)


def test_curve_data_carries_source():
    for c in (fat.sn_15_5ph_h1025_unnotched(), fat.sn_7050_t74_die_forging_kt3()):
        assert "MIL-HDBK-5J" in c.source and "verify" in c.source
    assert fat.sn_15_5ph_h1025_unnotched().r_ratio_data == 0.1
    with pytest.raises(Exception):
        fat.sn_7050_t74_die_forging_kt3().b_slope = 1.0     # frozen


# ---- 5. bad input ------------------------------------------------------------------------------
def test_bad_input_raises_naming_the_parameter():
    c = fat.sn_7050_t74_die_forging_kt3()
    lug = fat.point_surface_lug()
    with pytest.raises(ValueError, match="area_in2"):
        fat.point_surface_lug(area_in2=-0.2)
    with pytest.raises(ValueError, match="area_in2"):
        fat.point_piston_rod(area_in2=0.0)
    with pytest.raises(ValueError, match="kind"):
        fat.RupturePoint("x", 1.0, "shear", None, "")
    with pytest.raises(ValueError, match="r_ratio_fixed"):
        fat.RupturePoint("x", 1.0, "tension_only", 1.0, "")
    with pytest.raises(ValueError, match="scatter_factor"):
        fat.damage_model(c, lug, scatter_factor=0.0)
    with pytest.raises(ValueError, match="scatter_factor"):
        fat.allowable_frequency(c, 20.0, scatter_factor=-4.0)
    for b in (0.0, -0.1, 1.5, math.nan):
        with pytest.raises(ValueError, match="budget"):
            fat.budget_used(0.01, budget=b)
        with pytest.raises(ValueError, match="budget"):
            fat.allowable_frequency(c, 20.0, budget=b)
    with pytest.raises(ValueError, match="flight_time_s"):
        fat.allowable_frequency(c, 20.0, flight_time_s=0.0)
    with pytest.raises(ValueError, match="freq_hz"):
        fat.allowable_stress_for_frequency(c, 0.0)
    with pytest.raises(ValueError, match="r_ratio"):
        fat.cycles_to_failure(c, 20.0, 1.0)
    with pytest.raises(ValueError, match="smax_ksi"):
        fat.cycles_to_failure(c, math.nan)
    with pytest.raises(ValueError, match="b_slope"):
        fat.SNCurve("x", 10.0, -4.0, 0.0, 0.0, 1e12, "")
    with pytest.raises(ValueError, match="n_cutoff_cycles"):
        fat.sn_7050_t74_die_forging_kt3(n_cutoff_cycles=0.5)
    with pytest.raises(ValueError, match="stack_size"):
        fat.rainflow_state_new(3)
    with pytest.raises(ValueError, match="load_min_lbf"):
        fat.cycle_stress(lug, c, -10.0, 10.0)
    with pytest.raises(ValueError, match="values"):
        fat.rainflow_cycles([1.0, math.inf, 0.0])
    state = fat.rainflow_state_new()
    with pytest.raises(ValueError, match="dt_s"):
        fat.update_damage_rate(state, 0.0, 1.0)
    with pytest.raises(ValueError, match="tau_s"):
        fat.update_damage_rate(state, 0.01, -1.0)
