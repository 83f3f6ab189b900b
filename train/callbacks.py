"""Training callbacks: the benchmark evaluation on dev scenarios and the periodic checkpoints.

Both count environment steps (``model.num_timesteps``, all envs together), so their cadence does not
depend on ``n_envs`` and carries on across ``--resume``.
"""
from __future__ import annotations

import json
import math
import os
import time

from stable_baselines3.common.callbacks import BaseCallback

from evaluate.benchmark.flights import KEEP, fly_scenarios
from evaluate.benchmark.scoring import leaderboard_row
from evaluate.benchmark.suites import suite_scenarios
from evaluate.outputs import atomic_write_json, dumps_json
from hydro_env.env import ElevatorOMFEnv
from monitors.base import KeepMonitor
from monitors.policy import PolicyMonitor

from .model_io import observation_adapter, save_model_dir


def _next_multiple(n: int, freq: int) -> int:
    return (n // freq + 1) * freq if freq > 0 else 0


class BenchmarkEvalCallback(BaseCallback):
    """Every ``eval_freq`` steps, flies the current policy (deterministic, with the current
    normalisation statistics) on the first ``n_scenarios`` scenarios of the ``dev`` suite through the
    benchmark's own ``fly_scenarios()`` and ``leaderboard_row()``: the logged ``eval/score`` is the
    benchmark score on those flights. The best model so far is saved to ``out/best/`` (model.zip, vecnormalize.json,
    config.yml, eval.json) and every evaluation is appended to ``out/eval.jsonl``."""

    def __init__(self, eval_freq: int, n_scenarios: int, out_dir: str, cfg: dict, suite: str = "dev", verbose: int = 0):
        super().__init__(verbose)
        self.eval_freq, self.n_scenarios, self.out_dir, self.cfg, self.suite = eval_freq, n_scenarios, out_dir, cfg, suite
        self.best_score = -math.inf
        best = os.path.join(out_dir, "best", "eval.json")
        if os.path.exists(best):  # a resumed run keeps its best
            with open(best) as fh:
                self.best_score = float(json.load(fh)["score"])
        self._scenarios = None
        self._damaging_seeds = None
        self._env = None
        self.last = None

    def _init_callback(self) -> None:
        self._next = _next_multiple(self.model.num_timesteps, self.eval_freq)

    def _prepare(self):
        self._scenarios = suite_scenarios(self.suite)[: self.n_scenarios]
        self._env = ElevatorOMFEnv()
        # which OMFs are damaging: the benchmark's keep reference, flown once
        keep = fly_scenarios({KEEP: KeepMonitor()}, self._scenarios, env=self._env, oracle=False)
        self._damaging_seeds = {r["seed"] for r in keep if r["damaging"]}

    def evaluate(self) -> dict:
        if self._scenarios is None:
            self._prepare()
        t0 = time.perf_counter()
        monitor = PolicyMonitor.from_model(self.model, observation_adapter(self.model, self.cfg, copy_stats=True))
        outcomes = fly_scenarios({monitor.name: monitor}, self._scenarios, self._damaging_seeds, env=self._env)
        m = leaderboard_row(outcomes)
        m["timesteps"] = int(self.model.num_timesteps)
        m["eval_s"] = time.perf_counter() - t0
        return m

    def _on_step(self) -> bool:
        if self.eval_freq <= 0 or self.model.num_timesteps < self._next:
            return True
        self._next = _next_multiple(self.model.num_timesteps, self.eval_freq)
        m = self.evaluate()
        self.last = m
        for k in ("score", "damaging_detected", "omf_detected", "false_passivations", "wrong_lane",
                  "early_passivations", "budget_used_median", "latency_periods_median"):
            v = m[k]
            if not (isinstance(v, float) and math.isnan(v)):
                self.logger.record(f"eval/{k}", v)
        with open(os.path.join(self.out_dir, "eval.jsonl"), "a") as fh:
            fh.write(dumps_json(m, indent=None))
        if self.verbose:
            print(f"eval @ {m['timesteps']}: score {m['score']:.3f}, damaging {m['damaging_detected']}/"
                  f"{m['damaging_total']}, false {m['false_passivations']}, wrong {m['wrong_lane']} "
                  f"({m['eval_s']:.1f} s)", flush=True)
        if m["score"] > self.best_score:
            self.best_score = m["score"]
            d = os.path.join(self.out_dir, "best")
            save_model_dir(self.model, d, self.cfg)
            atomic_write_json(os.path.join(d, "eval.json"), m)
        return True


class CheckpointEveryCallback(BaseCallback):
    """Every ``save_freq`` steps: ``out/checkpoints/step_<N>/`` with model.zip, vecnormalize.json,
    config.yml (and replay_buffer.pkl for DQN when ``save_replay_buffer``): resumable with
    ``--resume out/checkpoints/step_<N>/model.zip`` and scorable with ``--policy`` as it is."""

    def __init__(self, save_freq: int, out_dir: str, cfg: dict, save_replay_buffer: bool = False, verbose: int = 0):
        super().__init__(verbose)
        self.save_freq, self.out_dir, self.cfg, self.save_replay_buffer = save_freq, out_dir, cfg, save_replay_buffer
        self.saved: list[str] = []

    def _init_callback(self) -> None:
        self._next = _next_multiple(self.model.num_timesteps, self.save_freq)

    def _on_step(self) -> bool:
        if self.save_freq <= 0 or self.model.num_timesteps < self._next:
            return True
        self._next = _next_multiple(self.model.num_timesteps, self.save_freq)
        d = os.path.join(self.out_dir, "checkpoints", f"step_{self.model.num_timesteps:09d}")
        save_model_dir(self.model, d, self.cfg, replay_buffer=self.save_replay_buffer)
        self.saved.append(d)
        if self.verbose:
            print(f"checkpoint {d}", flush=True)
        return True
