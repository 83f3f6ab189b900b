"""Speed benchmark of the numba plant: ``python -m evaluate bench [--json FILE]``.

* plant_ns_per_substep: wall time of one integrator sub-step of the full two-lane plant (computer
  frames included, nothing recorded), at the validated step, one core; best of several repeats.
* realtime_factor: simulated seconds per wall second on one core (= substep_s / time per sub-step).
* jit_cold_start_s: a fresh interpreter with an empty numba cache: import + compile + 1 frame.
* jit_warm_start_s: a fresh interpreter with the cache filled: import + load + 1 frame.
* plant_with_fatigue_ns_per_substep: the same with the four online rainflow counters running.
* omf_sweep_208_freqs_s: the thesis's electrical-OMF sweep (Run_EF.m), all cores.
"""
from __future__ import annotations

import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

from hydro_env import PlantParameters, calibrated
from hydro_env import fatigue as F
from hydro_env.checks import number
from hydro_env.env import ElevatorOMFEnv
from hydro_env.plant import kernel as K
from hydro_env.plant import layout as L
from hydro_env.vector_env import ElevatorOMFVectorEnv

from .model.omf_sweeps import run_sweep
from .outputs import atomic_write_json, check_output_path


_START_SNIPPET = (
    "import time; t=time.perf_counter(); import hydro_env; "
    "hydro_env.simulate(hydro_env.PlantParameters(), 0.0, duration_s=0.002); "
    "print(time.perf_counter()-t)"
)


def _start_time(cache_dir: str) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-c", _START_SNIPPET], env=env, capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip().splitlines()[-1])


def plant_speed(params: PlantParameters, seconds: float = 5.0, repeats: int = 3, fatigue: bool = False) -> dict:
    ts = params.glob[L.GP_FRAME_PERIOD]
    n_frames = int(round(seconds / ts))
    cmd = 5.0 * np.sin(2 * np.pi * 1.0 * np.arange(n_frames) * ts)  # a 1 Hz, 5 deg manoeuvre
    hm = np.zeros(n_frames)
    dx, aux, work = K.new_work()
    empty = np.zeros((0, L.N_SIG))
    x, d = params.initial_state()
    fat, model = (F.kernel_rainflow_states(), F.kernel_damage_models()) if fatigue else K.NO_FATIGUE
    K.advance_frames(x, d, params.lane, params.glob, fat, model, cmd[:2], hm[:2], dx, aux, work, empty, 0, 0)
    best = np.inf
    for _ in range(repeats):
        x, d = params.initial_state()
        if fatigue:
            fat = F.kernel_rainflow_states()
        t0 = time.perf_counter()
        status, _rows = K.advance_frames(x, d, params.lane, params.glob, fat, model, cmd, hm, dx, aux,
                                         work, empty, 0, 0)
        best = min(best, time.perf_counter() - t0)
        if status >= 0:
            raise RuntimeError("plant diverged during the benchmark")
    n_sub = n_frames * int(params.glob[L.GP_SUBSTEPS])
    return {"plant_ns_per_substep": best / n_sub * 1e9, "realtime_factor": seconds / best,
            "substep_s": params.glob[L.GP_DT], "integrator": params.values["integrator"],
            "simulated_s": seconds}


def _make_single_env():
    return ElevatorOMFEnv()


def env_speed(steps: int = 1000, num_envs: int = 64, subproc_envs: int = 8, repeats: int = 5) -> dict:
    """Simulated seconds per wall second through the Python APIs at the default decision period:
    the single env (one core), the native batch (num_envs, all cores), SB3's SubprocVecEnv over
    single envs (subproc_envs worker processes), all with action 0 (keep)."""
    out = {}
    env = ElevatorOMFEnv()
    dt_step = env.decision_frames * env.batch.frame_s
    venv = ElevatorOMFVectorEnv(num_envs=num_envs)
    env.reset(seed=0)
    for _ in range(20):
        env.step(0)
    venv.reset(seed=0)
    acts = np.zeros(num_envs, dtype=np.int64)
    for _ in range(5):
        venv.step(acts)
    try:
        from stable_baselines3.common.vec_env import SubprocVecEnv
    except ImportError:  # the train extra is not installed
        sub = None
    else:
        sub = SubprocVecEnv([_make_single_env for _ in range(subproc_envs)])
        sub.reset()
        sub_acts = np.zeros(subproc_envs, dtype=np.int64)
        for _ in range(20):
            sub.step(sub_acts)
    k_vec = max(20, steps // 10)
    k_sub = max(50, steps // 4)
    # the three measured in alternation, best of each: on a shared machine the load changes from
    # one second to the next, and the ratios are the figures of merit
    best_env = best_vec = best_sub = np.inf
    for rep in range(repeats):
        env.reset(seed=rep)
        t0 = time.perf_counter()
        for _ in range(steps):
            _o, _r, term, trunc, _i = env.step(0)
            if term or trunc:
                env.reset()
        best_env = min(best_env, time.perf_counter() - t0)
        t0 = time.perf_counter()
        for _ in range(k_vec):
            venv.step(acts)
        best_vec = min(best_vec, time.perf_counter() - t0)
        if sub is not None:
            t0 = time.perf_counter()
            for _ in range(k_sub):
                sub.step(sub_acts)
            best_sub = min(best_sub, time.perf_counter() - t0)
    out["env_realtime_factor"] = steps * dt_step / best_env
    out["env_step_us"] = best_env / steps * 1e6
    out["vector_realtime_factor"] = num_envs * k_vec * dt_step / best_vec
    out["vector_num_envs"] = num_envs
    if sub is None:
        out["subproc_realtime_factor"] = None
    else:
        sub.close()
        out["subproc_realtime_factor"] = subproc_envs * k_sub * dt_step / best_sub
        out["subproc_num_envs"] = subproc_envs
    return out


def run(seconds: float = 5.0) -> dict:
    params = PlantParameters(calibrated())
    res = plant_speed(params, seconds)
    fat = plant_speed(params, seconds, fatigue=True)
    res["plant_with_fatigue_ns_per_substep"] = fat["plant_ns_per_substep"]
    res["realtime_factor_with_fatigue"] = fat["realtime_factor"]
    t0 = time.perf_counter()
    run_sweep(params.values, progress=False)
    res["omf_sweep_208_freqs_s"] = time.perf_counter() - t0
    res["omf_sweep_jobs"] = os.cpu_count()
    res.update(env_speed())
    res["vector_over_env"] = res["vector_realtime_factor"] / res["env_realtime_factor"]
    if res["subproc_realtime_factor"] is not None:
        res["vector_over_subproc"] = res["vector_realtime_factor"] / res["subproc_realtime_factor"]
    with tempfile.TemporaryDirectory() as cache:
        res["jit_cold_start_s"] = _start_time(cache)
        res["jit_warm_start_s"] = min(_start_time(cache) for _ in range(3))
    res["machine"] = {"cpu_count": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                      "python": platform.python_version()}
    return res


def main(json_path: str | None = None, seconds: float = 5.0, force: bool = False) -> int:
    seconds = number("--seconds (simulated seconds per measurement)", seconds, 0.1, 3600.0)
    if json_path:
        check_output_path(json_path, force, "--json")
    res = run(seconds)
    print(f"plant_ns_per_substep  {res['plant_ns_per_substep']:8.1f} ns   (target <= 200; {res['integrator']}, "
          f"dt = {res['substep_s']:g} s)")
    print(f"realtime_factor       {res['realtime_factor']:8.1f} x    (target >= 50, one core)")
    print(f"with fatigue counters {res['plant_with_fatigue_ns_per_substep']:8.1f} ns   "
          f"({res['realtime_factor_with_fatigue']:.1f}x real time)")
    print(f"omf_sweep_208_freqs_s {res['omf_sweep_208_freqs_s']:8.2f} s    (target <= 20 on 2 cores; "
          f"{res['omf_sweep_jobs']} workers)")
    print(f"env_realtime_factor   {res['env_realtime_factor']:8.1f} x    (single env, one core, "
          f"{res['env_step_us']:.0f} us per 20 ms step; target >= 50)")
    vs_env = res["vector_realtime_factor"] / res["env_realtime_factor"]
    print(f"vector_realtime_factor{res['vector_realtime_factor']:8.1f} x    (native batch of {res['vector_num_envs']}, "
          f"all cores: {vs_env:.1f}x the single env; target >= 4x)")
    if res["subproc_realtime_factor"] is not None:
        vs_sub = res["vector_realtime_factor"] / res["subproc_realtime_factor"]
        print(f"subproc_realtime_factor{res['subproc_realtime_factor']:7.1f} x    (SB3 SubprocVecEnv, "
              f"{res['subproc_num_envs']} workers: the batch is {vs_sub:.1f}x this; target >= 5x)")
    print(f"jit_cold_start_s      {res['jit_cold_start_s']:8.2f} s")
    print(f"jit_warm_start_s      {res['jit_warm_start_s']:8.2f} s    (target <= 1)")
    if json_path:
        atomic_write_json(json_path, res)
        print(f"wrote {json_path}")
    return 0
