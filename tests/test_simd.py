"""The SIMD block kernel (simd.py, kernel._advance_block): eight plants per vector, the same bits
as each plant alone."""
import math

import numpy as np
import pytest
from numba import njit

from hydro_env import fatigue as F
from hydro_env.plant import kernel as K
from hydro_env.plant import layout as L
from hydro_env.plant.simd import (all_plants, any_plant, block_view, column_view, ld, ld2, plant_value, plant_view,
                                  select, st, vabs, vsqrt)
from hydro_env.plant.surface import (kinematics_at, kinematics_lookup, real_kinematics, refit_kinematics,
                                     series_stiffness)
from hydro_env.params import PlantParameters
from hydro_env.scenarios import ScenarioGenerator
from hydro_env.vector_env import ElevatorOMFVectorEnv


@njit(error_model="numpy")
def _generic_law(a, b):
    """A little of everything the physics uses, on floats or vectors alike."""
    r = vsqrt(vabs(a)) * b - a / (b + 3.0)
    r = select(a > b, r, -r * 0.5)
    if all_plants(a > -1e300):
        r = r + 1.0
    if any_plant(b > 1e300):
        r = r * 0.0
    return select((a < 0.0) | (b < 0.0), r, r + 2.0)


@njit(error_model="numpy")
def _run_generic_scalar(a, b, out):
    for i in range(a.shape[0]):
        out[i] = _generic_law(a[i], b[i])


@njit(error_model="numpy")
def _run_generic_block(a, b, out):
    av, bv, ov = block_view(a), block_view(b), block_view(out)
    for i in range(a.shape[0]):
        st(ov, i, _generic_law(ld(av, i), ld(bv, i)))


def test_vector_operations_give_the_scalar_bits():
    rng = np.random.default_rng(0)
    a = rng.normal(0, 100, (64, 8))
    b = rng.normal(0, 10, (64, 8))
    a[3, 2], b[5, 1] = 0.0, -0.0
    out_v = np.zeros((64, 8))
    _run_generic_block(a, b, out_v)
    out_s = np.zeros(64 * 8)
    _run_generic_scalar(a.ravel(), b.ravel(), out_s)
    assert np.array_equal(out_v.ravel(), out_s)


@njit
def _views(block2, block3, plant1, plant2):
    v2, v3 = block_view(block2), block_view(block3)
    c2, c3 = column_view(block2, 3), column_view(block3, 5)
    st(c2, 1, 7.0)
    st(v2, 2, ld(v2, 0) * 2.0)
    return (plant_value(ld2(v3, 1, 2), 4), ld2(c3, 1, 2), ld(c2, 1), ld(plant_view(plant1), 2),
            ld2(plant_view(plant2), 1, 1))


def test_memory_views_address_the_right_elements():
    b2 = np.arange(32.0).reshape(4, 8)
    b3 = np.arange(48.0).reshape(2, 3, 8)
    got = _views(b2, b3, np.arange(5.0), np.arange(6.0).reshape(2, 3))
    assert got == (b3[1, 2, 4], b3[1, 2, 5], 7.0, 2.0, 4.0)
    assert b2[1, 3] == 7.0
    assert np.array_equal(b2[2], 2.0 * np.arange(8.0))


def test_kinematics_quadratics_match_the_law_of_cosines():
    """The per-frame fit (surface.refit_kinematics) against eq 3.37-3.38 over the stroke, both lanes
    of the force-fight tolerance set, within the +-0.01 in a ram moves in a frame."""
    from hydro_env.params import thesis_force_fight
    p = PlantParameters(thesis_force_fight())
    d = np.zeros(L.N_DISC)
    worst = np.zeros(3)
    table = np.zeros(3)  # the 4097-point tables (surface.kinematics_table) the fit replaced, same points
    for lane in range(2):
        lp = p.lane[lane]
        for xc in np.linspace(-1.2, 1.2, 25):
            refit_kinematics(d, p.lane, lane, xc)
            for e in np.linspace(-0.01, 0.01, 9):
                th_fit, inv_arm_fit, k_fit = kinematics_at(d, lane, xc + e)
                th, arm = real_kinematics(xc + e, lp[L.LP_NEUTRAL_LENGTH], lp[L.LP_HINGE_DISTANCE],
                                          lp[L.LP_HORN_RADIUS], lp[L.LP_NEUTRAL_ANGLE])
                k = series_stiffness(lp[L.LP_LUG_STIFFNESS], lp[L.LP_ACTUATOR_STIFFNESS], arm)
                worst = np.maximum(worst, [abs(th_fit - th), abs(inv_arm_fit * arm - 1.0), abs(k_fit / k - 1.0)])
                th_t, inv_arm_t, k_t = kinematics_lookup(p.kin, lane, xc + e, p.glob[L.GP_KIN_X0], p.glob[L.GP_KIN_INV_H])
                table = np.maximum(table, [abs(th_t - th), abs(inv_arm_t * arm - 1.0), abs(k_t / k - 1.0)])
    print("worst errors, fit: angle %.2e rad, 1/arm %.2e, stiffness %.2e (relative)" % tuple(worst))
    print("worst errors, table: angle %.2e rad, 1/arm %.2e, stiffness %.2e (relative)" % tuple(table))
    assert worst[0] < 5e-9  # rad: a lug torque error below 0.05 lbf.in at 1e7 lbf.in/rad
    assert worst[1] < 2.5e-8 and worst[2] < 2.5e-8
    assert np.all(worst <= table)  # no worse than the tables the validation was first run with


def _plants(n, seed):
    """n plants in assorted OMF scenarios (all kinds, waveforms, tolerance draws), reset by the env."""
    venv = ElevatorOMFVectorEnv(num_envs=n, scenario_generator=ScenarioGenerator(duration_s=1.0, segment_duration_range_s=(0.2, 0.8),
                                                                            healthy_fraction=0.2))
    venv.reset(seed=seed)
    return venv.batch


@pytest.mark.parametrize("n", [1, 8, 13])
def test_block_kernel_reproduces_each_plant_alone(n):
    b = _plants(n, seed=3)
    nf = 60
    cmd = np.ascontiguousarray(b.cmd_pad[:, 1:1 + nf])
    hm = np.ascontiguousarray(b.hm_pad[:, 1:1 + nf])
    x0, d0 = b.x.copy(), b.d.copy()
    if n > 4:  # one latched passivation in flight, one plant diverging at its first frame
        d0[2, L.D_LANE0 + L.N_LANE_DISC + L.DL_PASSIVATED_AT] = 0.05
        x0[4, L.N_LANE_STATE + L.S_P1] = np.nan
    runs = {}
    for name, fn in (("parallel", K.advance_batch), ("serial", K.advance_batch_serial), ("alone", None)):
        x, d, fat = x0.copy(), d0.copy(), b.fat.copy()
        out = np.zeros((n, nf, L.N_SIG))
        status = np.full(n, -7, dtype=np.int64)
        dx, aux, work = np.zeros((n, L.N_STATE)), np.zeros((n, L.N_AUX)), np.zeros((n, 6, L.N_STATE))
        if fn is None:
            for i in range(n):
                status[i], _rows = K.advance_frames(x[i], d[i], b.lp[i], b.gp, fat[i], b.fat_model, cmd[i], hm[i], dx[i],
                                                    aux[i], work[i], out[i], b.nsub, 0)
        else:
            fn(x, d, b.lp, b.gp, fat, b.fat_model, cmd, hm, dx, aux, work, out, b.nsub, status)
        runs[name] = (x, d, fat, out, status)
    ref = runs["alone"]
    if n > 4:
        assert ref[4][4] >= 0 and ref[1][4, L.D_FRAME] == d0[4, L.D_FRAME] + 1  # stopped after its first frame
        assert np.all(ref[4][np.arange(n) != 4] == -1)
    for name in ("parallel", "serial"):
        for got, want in zip(runs[name], ref):
            # the NaN plant: equal_nan for its state; everything else bit for bit
            assert np.array_equal(got, want, equal_nan=True), name
    healthy = np.arange(n) != 4 if n > 4 else np.ones(n, dtype=bool)
    assert np.all(np.isfinite(ref[0][healthy]))
    assert np.all(ref[2][healthy][:, :, F.S_STARTED] == 1.0)  # the counters were fed


def test_block_kernel_runs_non_default_integrators_plant_by_plant():
    """Heun / RK4 and other recording rates are not blocked: advance_batch falls back to the
    per-plant kernel, and says so by giving the per-plant bits."""
    p = PlantParameters(integrator="heun")
    n, nf = 9, 5
    x0 = np.stack([p.initial_state()[0]] * n)
    d0 = np.stack([p.initial_state()[1]] * n)
    lp = np.stack([p.lane] * n)
    cmd = np.tile(np.linspace(0, 3, nf), (n, 1))
    hm = np.zeros((n, nf))
    fat = np.zeros((n, 0, 1))
    outs = []
    for fn in (K.advance_batch, None):
        x, d = x0.copy(), d0.copy()
        out = np.zeros((n, nf, L.N_SIG))
        status = np.zeros(n, dtype=np.int64)
        dx, aux, work = np.zeros((n, L.N_STATE)), np.zeros((n, L.N_AUX)), np.zeros((n, 6, L.N_STATE))
        if fn is None:
            for i in range(n):
                K.advance_frames(x[i], d[i], lp[i], p.glob, fat[i], np.zeros((0, 1)), cmd[i], hm[i], dx[i], aux[i],
                                 work[i], out[i], int(p.glob[L.GP_SUBSTEPS]), 0)
        else:
            fn(x, d, lp, p.glob, fat, np.zeros((0, 1)), cmd, hm, dx, aux, work, out, int(p.glob[L.GP_SUBSTEPS]), status)
        outs.append((x, out))
    assert np.array_equal(outs[0][0], outs[1][0]) and np.array_equal(outs[0][1], outs[1][1])
    assert math.isfinite(outs[0][0].sum())
