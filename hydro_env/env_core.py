"""The episode machinery shared by the single and the batched environment (one copy of the logic).

A ``PlantBatch`` holds N plants as stacked arrays (state, memory, lane parameters, fatigue
counters) and steps them all in one numba call: ``advance_batch`` (parallel over
plants) or ``advance_batch_serial`` for a batch of one. It turns the recorded 500 Hz frames into
what the flight-control computer sees (observations, with sensor noise and quantisation), scores
the fatigue damage against the exposure budget and keeps the episode bookkeeping.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import fatigue as F
from .observe import N_NOISE, observe_batch
from .params import PlantParameters
from .plant import kernel as K
from .plant import layout as L

# observation features per 500 Hz frame, and the fixed physical ranges that scale them to ~[-1, 1]
FEATURES = ("lvdt_in_1", "lvdt_in_2", "delta_p_psi_1", "delta_p_psi_2", "current_cmd_ma_1", "current_cmd_ma_2",
            "surface_cmd_deg", "mode_1", "mode_2")
FEATURE_SCALE = np.array([2.0, 2.0, 3000.0, 3000.0, 8.0, 8.0, 25.0, 1.0, 1.0])
N_FEATURES = len(FEATURES)


REWARD_TERMS = ("damage", "false_passivation", "structure", "surface_lost")


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the reward terms (all in units of the exposure budget)."""

    damage_weight: float = 1.0  # per unit of budget spent
    false_passivation_penalty: float = 1.0  # passivating a healthy lane
    structure_penalty: float = 1.0  # budget spent: the structure's fatigue allowance is gone
    surface_lost_penalty: float = 1.0  # both lanes passivated

    def __post_init__(self):
        for k, v in self.__dict__.items():
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"reward {k} must be a finite number >= 0, got {v!r}")


def exposure_budget(exposure_s: float, flight_budget: float = F.BUDGET_PER_FLIGHT,
                    flight_time_s: float = F.FLIGHT_TIME_S) -> float:
    """Miner damage an OMF may cause in ``exposure_s``: the flight's 10 % (thesis 4.3.1, scatter
    factor 4 in the damage) pro-rated to the exposure window."""
    return flight_budget * exposure_s / flight_time_s


@njit(cache=True)
def _gather_inputs(cmd_pad, hm_pad, frame, last, cmd, hm):
    """The next decision period's command and hinge moment of every plant
    (each series held at its last value past its end)."""
    for i in range(cmd.shape[0]):
        for k in range(cmd.shape[1]):
            j = min(frame[i] + k, last[i])
            cmd[i, k] = cmd_pad[i, j]
            hm[i, k] = hm_pad[i, j]


@njit(cache=True)
def _score(damage_now, damage_prev, budget, passivated_at, false_pass, frame, n_frames, w_damage, w_false,
           w_structure, w_surface, d_used, terms, rewards, terminated, truncated):
    """The step's reward terms (module doc of env.py, "Rewards") and episode ends, per plant:
    damage spent this step in units of the budget, a false passivation, the budget spent
    (structure), both lanes passivated (surface lost)."""
    for i in range(damage_now.shape[0]):
        damage = damage_now[i, 0]
        for r in range(1, damage_now.shape[1]):
            damage = max(damage, damage_now[i, r])
        d_used[i] = (damage - damage_prev[i]) / budget
        damage_prev[i] = damage
        spent = damage / budget >= 1.0
        both = passivated_at[i, 0] >= 0.0 and passivated_at[i, 1] >= 0.0
        terms[i, 0] = -w_damage * d_used[i]
        terms[i, 1] = -w_false * (1.0 if false_pass[i] else 0.0)
        terms[i, 2] = -w_structure * (1.0 if spent else 0.0)
        terms[i, 3] = -w_surface * (1.0 if both else 0.0)
        rewards[i] = terms[i, 0] + terms[i, 1] + terms[i, 2] + terms[i, 3]
        terminated[i] = spent or both
        truncated[i] = not terminated[i] and frame[i] >= n_frames[i]


class PlantBatch:
    """N plants stepped together; plant i is reset with its own scenario."""

    def __init__(self, n: int, base_params: dict, decision_frames: int, window_frames: int, exposure_s: float,
                 reward: RewardConfig, parallel: bool):
        self.n = n
        self.base_params = dict(base_params)
        p0 = PlantParameters(self.base_params)
        self.gp = p0.glob.copy()
        self.nsub = int(self.gp[L.GP_SUBSTEPS])
        self.frame_s = float(self.gp[L.GP_FRAME_PERIOD])
        self.decision_frames = decision_frames
        self.window_frames = window_frames
        self.budget = exposure_budget(exposure_s)
        self.reward_cfg = reward
        self._advance = K.advance_batch if parallel else K.advance_batch_serial
        self.x = np.zeros((n, L.N_STATE))
        self.d = np.zeros((n, L.N_DISC))
        self.lp = np.zeros((n, 2, L.N_LANE_PARAM))
        self.fat = np.zeros((n,) + F.kernel_rainflow_states().shape)
        self.fat_model = F.kernel_damage_models()
        self.dx = np.zeros((n, L.N_STATE))
        self.aux = np.zeros((n, L.N_AUX))
        self.work = np.zeros((n, 6, L.N_STATE))
        self.out = np.zeros((n, decision_frames, K.N_SIG))
        self.status = np.zeros(n, dtype=np.int64)
        self.cmd = np.zeros((n, decision_frames))
        self.hm = np.zeros((n, decision_frames))
        self.history = np.zeros((n, window_frames, N_FEATURES))
        self.feats = np.zeros((n, decision_frames, N_FEATURES))
        self.noise = np.zeros((n, N_NOISE))
        self.seeds = np.zeros(n, dtype=np.uint64)
        self.terms = np.zeros((n, 4))
        self.d_used = np.zeros(n)
        self.damage_now = np.zeros((n, L.N_FATIGUE))
        self._fat_scratch = np.zeros(self.fat.shape[2])
        # episode bookkeeping
        self.scenarios = [None] * n
        # each plant's command and hinge-moment series, padded into (n, longest) arrays: one gather
        # fills every plant's inputs; last_input[i] is the last frame of plant i's series
        self.cmd_pad = np.zeros((n, 1))
        self.hm_pad = np.zeros((n, 1))
        self.omf_onset_s = np.full(n, np.inf)
        self.omf_lane = np.zeros(n, dtype=np.int64)
        self.last_input = np.zeros(n, dtype=np.int64)
        self.frame = np.zeros(n, dtype=np.int64)
        self.n_frames = np.zeros(n, dtype=np.int64)
        self.damage_prev = np.zeros(n)
        self.passivated_at = np.full((n, 2), -1.0)
        self.detection_time = np.full(n, np.nan)

    def fork(self) -> "PlantBatch":
        """An independent copy in the current state (every array copied; scenarios shared, they are
        never written): a branch that steps on without touching this one."""
        new = copy.copy(self)
        for k, v in vars(self).items():
            if isinstance(v, np.ndarray):
                setattr(new, k, v.copy())
        new.scenarios = list(self.scenarios)
        return new

    # ------------------------------------------------------------------ reset
    def reset_plant(self, i: int, scenario) -> None:
        values = scenario.parameter_values(self.base_params)
        p = PlantParameters(values)
        if not np.array_equal(p.glob, self.gp):
            raise ValueError("a scenario may only change per-actuator parameters (tolerances); the global "
                             "parameters must equal the environment's")
        x, d = p.initial_state()
        self.x[i], self.d[i], self.lp[i] = x, d, p.lane
        self.fat[i] = F.kernel_rainflow_states(self.fat.shape[2] - F.STATE_HEADER)
        omf = scenario.omf_object()
        if omf is not None:
            omf.write(self.d[i])
        self.scenarios[i] = scenario
        self.n_frames[i] = scenario.n_frames(self.frame_s)
        cmd = np.asarray(scenario.command_deg(self.frame_s), dtype=np.float64)
        hm = np.asarray(scenario.hinge_moment_inlbf(self.frame_s), dtype=np.float64)
        n_in = len(cmd)
        if n_in > self.cmd_pad.shape[1]:
            grow = np.zeros((self.n, n_in - self.cmd_pad.shape[1]))
            self.cmd_pad = np.concatenate([self.cmd_pad, grow], axis=1)
            self.hm_pad = np.concatenate([self.hm_pad, grow], axis=1)
        self.last_input[i] = n_in - 1
        self.cmd_pad[i, :n_in] = cmd
        self.hm_pad[i, :n_in] = hm
        self.omf_onset_s[i] = np.inf if scenario.omf is None else float(scenario.omf["onset_s"])
        self.omf_lane[i] = 0 if scenario.omf is None else int(scenario.omf["lane"])
        nz = scenario.noise
        self.noise[i] = (nz.lvdt_noise_in, nz.lvdt_quantum_in, nz.pressure_noise_psi, nz.pressure_quantum_psi,
                         nz.current_noise_ma)
        self.seeds[i] = np.uint64(scenario.seed)
        self.terms[i] = 0.0
        self.d_used[i] = 0.0
        self.frame[i] = 0
        self.damage_prev[i] = 0.0
        self.damage_now[i] = 0.0
        self.passivated_at[i] = -1.0
        self.detection_time[i] = np.nan
        self.history[i] = 0.0
        # one computer frame of history before the first decision: the window starts filled with it
        self._fill_inputs(i)  # frame 0
        self._run(np.array([i]), frames=1)
        feat = np.zeros((1, 1, N_FEATURES))
        sl = slice(i, i + 1)
        observe_batch(self.out[sl], self.d[sl], self.noise[sl], self.seeds[sl], np.zeros(1, dtype=np.int64), 1, feat)
        self.history[i, :] = feat[0, 0]
        self.frame[i] = 1

    # ------------------------------------------------------------------ stepping
    def _fill_inputs(self, i: int) -> None:
        """Plant i's inputs for its next decision period (from its current frame)."""
        sl = slice(i, i + 1)
        _gather_inputs(self.cmd_pad[sl], self.hm_pad[sl], self.frame[sl], self.last_input[sl], self.cmd[sl],
                       self.hm[sl])

    def _run(self, idx: np.ndarray, frames: int) -> None:
        if frames == self.decision_frames and idx.size == self.n:
            self._advance(self.x, self.d, self.lp, self.gp, self.fat, self.fat_model, self.cmd, self.hm,
                          self.dx, self.aux, self.work, self.out, self.nsub, self.status)
            bad = np.flatnonzero(self.status >= 0)
        else:  # a subset or a partial window: the same kernel on copies of those rows
            sl = (idx,)
            x, d, fat = self.x[sl], self.d[sl], self.fat[sl]
            out = np.zeros((idx.size, frames, K.N_SIG))
            status = np.zeros(idx.size, dtype=np.int64)
            K.advance_batch_serial(x, d, self.lp[sl], self.gp, fat, self.fat_model,
                                   np.ascontiguousarray(self.cmd[sl][:, :frames]),
                                   np.ascontiguousarray(self.hm[sl][:, :frames]), self.dx[sl], self.aux[sl],
                                   self.work[sl], out, self.nsub, status)
            self.x[sl], self.d[sl], self.fat[sl] = x, d, fat
            self.out[sl, :frames] = out
            bad = idx[np.flatnonzero(status >= 0)]
            self.status[sl] = status
        if bad.size:
            from .simulate import PlantDivergedError
            i = int(bad[0])
            s = int(self.status[i])
            t = self.d[i, L.D_FRAME] * self.frame_s
            raise PlantDivergedError(f"plant {i} diverged: state {L.STATE_NAMES[s]!r} = {self.x[i, s]:.6g} became "
                                     f"non-finite or left its physical range at t = {t:.4f} s (scenario seed "
                                     f"{getattr(self.scenarios[i], 'seed', None)})")

    def observation(self, i: int) -> np.ndarray:
        return (self.history[i] / FEATURE_SCALE).astype(np.float32).ravel()

    def observations(self) -> np.ndarray:
        """All plants' observations, (n, window_frames * N_FEATURES) float32."""
        return (self.history / FEATURE_SCALE).astype(np.float32).reshape(self.n, -1)

    def apply_actions(self, actions: np.ndarray) -> np.ndarray:
        """Latch the passivations asked for (0 keep, 1 passivate actuator 1, 2 passivate actuator 2);
        returns, per plant, whether a healthy lane was newly passivated."""
        false_pass = np.zeros(self.n, dtype=bool)
        for i, a in enumerate(actions):
            if a == 0:
                continue
            lane = int(a) - 1
            if self.passivated_at[i, lane] >= 0:
                continue
            t = self.frame[i] * self.frame_s
            self.passivated_at[i, lane] = t
            self.d[i, L.D_LANE0 + lane * L.N_LANE_DISC + L.DL_PASSIVATED_AT] = t
            sc = self.scenarios[i]
            failed_lane = None if sc.omf is None else int(sc.omf["lane"]) - 1
            onset = math.inf if sc.omf is None else float(sc.omf["onset_s"])
            if failed_lane == lane and t >= onset:
                if math.isnan(self.detection_time[i]):
                    self.detection_time[i] = t
            else:
                false_pass[i] = True
        return false_pass

    def step(self, actions: np.ndarray):
        """Advance every plant one decision period. Returns (reward, terminated, truncated) arrays;
        ``info(i)`` / ``info_arrays()`` describe the step afterwards."""
        false_pass = self.apply_actions(actions)
        m, w = self.decision_frames, self.window_frames
        _gather_inputs(self.cmd_pad, self.hm_pad, self.frame, self.last_input, self.cmd, self.hm)
        self._run(np.arange(self.n), m)
        observe_batch(self.out, self.d, self.noise, self.seeds, self.frame, m, self.feats)
        if m >= w:
            self.history[:] = self.feats[:, m - w:]
        else:
            self.history[:] = np.concatenate([self.history[:, m:], self.feats], axis=1)
        self.frame += m
        F.damage_with_residue(self.fat, self.fat_model, self._fat_scratch, self.damage_now)
        rc = self.reward_cfg
        rewards = np.empty(self.n)
        terminated = np.empty(self.n, dtype=np.bool_)
        truncated = np.empty(self.n, dtype=np.bool_)
        _score(self.damage_now, self.damage_prev, self.budget, self.passivated_at, false_pass, self.frame,
               self.n_frames, rc.damage_weight, rc.false_passivation_penalty, rc.structure_penalty,
               rc.surface_lost_penalty, self.d_used, self.terms, rewards, terminated, truncated)
        return rewards, terminated, truncated

    def info_arrays(self) -> dict:
        """The info of every plant as arrays (gymnasium's vector info layout, masks added by the caller)."""
        t = self.frame * self.frame_s
        step_s = self.decision_frames * self.frame_s
        onset, lane = self.omf_onset_s, self.omf_lane.copy()
        return {"time_s": t.astype(float), "budget_used": self.damage_now.max(axis=1) / self.budget,
                "damage_rate_per_s": self.d_used * self.budget / step_s, "damage": self.damage_now.copy(),
                "omf_active": t >= onset, "omf_lane": lane, "lanes_passivated": self.passivated_at >= 0,
                "detection_time_s": self.detection_time.copy(), "reward_terms": self.terms.copy()}

    def info(self, i: int) -> dict:
        sc = self.scenarios[i]
        t = float(self.frame[i] * self.frame_s)
        damages = self.damage_now[i]
        d_used = float(self.d_used[i])
        terms = dict(zip(REWARD_TERMS, (float(v) for v in self.terms[i])))
        damage = float(np.max(damages))
        omf = sc.omf
        step_s = self.decision_frames * self.frame_s
        failed_lane = None if omf is None else int(omf["lane"])
        passivated = tuple(bool(v >= 0) for v in self.passivated_at[i])
        correct = None
        if failed_lane is not None:
            correct = passivated[failed_lane - 1] and not passivated[2 - failed_lane]
        return {
            "time_s": t,
            "reward_terms": terms,
            "damage": {"rod_1": float(damages[0]), "lug_1": float(damages[1]), "rod_2": float(damages[2]),
                       "lug_2": float(damages[3])},
            "damage_rate_per_s": d_used * self.budget / step_s,
            "budget_used": damage / self.budget,
            "budget": self.budget,
            "omf_active": bool(omf is not None and t >= float(omf["onset_s"])),
            "omf_onset_s": None if omf is None else float(omf["onset_s"]),
            "omf_lane": failed_lane,
            "omf_kind": None if omf is None else omf["kind"],
            "detection_time_s": None if math.isnan(self.detection_time[i]) else float(self.detection_time[i]),
            "lanes_passivated": passivated,
            "correct_isolation": correct,
            "scenario_seed": getattr(sc, "seed", None),
        }
