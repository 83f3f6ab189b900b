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
from .checks import integer
from .config import EnvConfig
from .observe import observe_batch
from .outcome import DETECTION, flight_outcome, passivation_verdict
from .params import PlantParameters, parameter_set
from .plant import kernel as K
from .plant import failures as FL
from .plant import layout as L

# observation features per 500 Hz frame (layout.F_*), and the fixed physical ranges that scale them to ~[-1, 1]
FEATURES = L.FEATURES
FEATURE_SCALE = np.array(L.FEATURE_SCALE)
N_FEATURES = L.N_FEATURES

REWARD_TERMS = L.REWARD_TERMS
DAMAGE_POINTS = L.DAMAGE_POINTS  # the four rupture points, in fatigue-counter order
# OMF kind codes: OMF_KIND_NAMES[info["omf_kind"]]; 0 = no OMF
OMF_KIND_NAMES = tuple(sorted(FL.FAILURE_TYPES, key=FL.FAILURE_TYPES.get))
assert OMF_KIND_NAMES[0] == "none" and [FL.FAILURE_TYPES[k] for k in OMF_KIND_NAMES] == list(range(len(OMF_KIND_NAMES)))
# info["diverged_state"] indexes this table (-1: not diverged)
STATE_NAMES = L.STATE_NAMES
DAMAGING_UNKNOWN = -1
MAX_PLANTS = 1_000_000  # in one PlantBatch

# The info of every step (single env, native batch, Gymnasium's sync/async vectors): the same keys at
# every step of every flight, each a Python bool, int or float (a bool / int64 / float64 array in a
# batch), in the info table's column order (layout.I_*). The env docstring's "Info" table describes them.
INFO_KEYS = L.INFO_KEYS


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
        terms[i, L.R_DAMAGE] = -w_damage * d_used[i]
        terms[i, L.R_FALSE_PASSIVATION] = -w_false * (1.0 if false_pass[i] else 0.0)
        terms[i, L.R_STRUCTURE] = -w_structure * (1.0 if spent else 0.0)
        terms[i, L.R_SURFACE_LOST] = -w_surface * (1.0 if both else 0.0)
        rewards[i] = terms[i, L.R_DAMAGE] + terms[i, L.R_FALSE_PASSIVATION] + terms[i, L.R_STRUCTURE] \
            + terms[i, L.R_SURFACE_LOST]
        terminated[i] = spent or both
        truncated[i] = not terminated[i] and frame[i] >= n_frames[i]


class PlantBatch:
    """N plants stepped together; plant i is reset with its own scenario.

    ``config`` (hydro_env.config.EnvConfig) sets the plant parameters, the decision period, the
    observation window, the budget and the reward weights; ``n`` is the number of plants (>= 1);
    ``parallel`` steps them with ``advance_batch`` (numba threads over plants) instead of
    ``advance_batch_serial`` (the same numbers: tests/test_simd.py). The single env is a batch of
    one, serial; the native batch of ``num_envs``, parallel when more than one."""

    def __init__(self, config: EnvConfig, n: int = 1, parallel: bool = False):
        if not isinstance(config, EnvConfig):
            raise ValueError(f"config must be a hydro_env.config.EnvConfig, got {type(config).__name__}")
        if not isinstance(parallel, (bool, np.bool_)):
            raise ValueError(f"parallel must be a bool, got {parallel!r}")
        self.config = config
        self.n = n = integer("n", n, 1, MAX_PLANTS)
        decision_frames, window_frames = config.decision_frames, config.window_frames
        self.base_params = parameter_set(config.parameter_set_name)
        p0 = PlantParameters(self.base_params)
        self.gp = p0.glob.copy()
        self.nsub = int(self.gp[L.GP_SUBSTEPS])
        self.frame_s = float(self.gp[L.GP_FRAME_PERIOD])
        self.decision_frames = decision_frames
        self.window_frames = window_frames
        self.budget = exposure_budget(config.exposure_s)
        self.reward_cfg = config.reward
        self._advance = K.advance_batch if parallel else K.advance_batch_serial
        self.x = np.zeros((n, L.N_STATE))
        self.d = np.zeros((n, L.N_DISC))
        self.lp = np.zeros((n, 2, L.N_LANE_PARAM))
        self.fat = np.zeros((n,) + F.kernel_rainflow_states().shape)
        self.fat_model = F.kernel_damage_models()
        self.dx = np.zeros((n, L.N_STATE))
        self.aux = np.zeros((n, L.N_AUX))
        self.work = np.zeros((n, 6, L.N_STATE))
        self.out = np.zeros((n, decision_frames, L.N_SIG))
        self.status = np.zeros(n, dtype=np.int64)
        self.cmd = np.zeros((n, decision_frames))
        self.hm = np.zeros((n, decision_frames))
        self.history = np.zeros((n, window_frames, N_FEATURES))
        self.feats = np.zeros((n, decision_frames, N_FEATURES))
        self.noise = np.zeros((n, L.N_NOISE))
        self.seeds = np.zeros(n, dtype=np.uint64)
        self.terms = np.zeros((n, L.N_REWARD_TERMS))
        self.d_used = np.zeros(n)
        self.damage_now = np.zeros((n, L.N_FATIGUE))
        self._fat_scratch = np.zeros(self.fat.shape[2])
        # episode bookkeeping
        self.scenarios = [None] * n
        self.ready = False  # every plant has been reset once (stepping before that is refused)
        # each plant's command and hinge-moment series, padded into (n, longest) arrays: one gather
        # fills every plant's inputs; last_input[i] is the last frame of plant i's series
        self.cmd_pad = np.zeros((n, 1))
        self.hm_pad = np.zeros((n, 1))
        # the flight's OMF; a healthy flight has the info's "no OMF" values: lane 0, kind 0, onset +inf
        # (never), frequency and amplitude 0 (no NaN in the info: Gymnasium's checker compares infos with ==)
        self.omf_onset_s = np.full(n, np.inf)
        self.omf_lane = np.zeros(n, dtype=np.int64)
        self.omf_kind = np.zeros(n, dtype=np.int64)
        self.omf_frequency_hz = np.zeros(n)
        self.omf_amplitude = np.zeros(n)
        self.damaging = np.full(n, DAMAGING_UNKNOWN, dtype=np.int64)
        self.diverged_state = np.full(n, -1, dtype=np.int64)
        self.last_input = np.zeros(n, dtype=np.int64)
        self.frame = np.zeros(n, dtype=np.int64)
        self.n_frames = np.zeros(n, dtype=np.int64)
        self.damage_prev = np.zeros(n)
        self.passivated_at = np.full((n, 2), -1.0)
        self.detection_time = np.full(n, np.inf)
        self._info = np.zeros((n, L.N_INFO))

    def fork(self) -> "PlantBatch":
        """An independent copy in the current state (every array copied; scenarios shared, they are
        never written): a branch that steps on without touching this one."""
        new = copy.copy(self)
        for k, v in vars(self).items():
            if isinstance(v, np.ndarray):
                setattr(new, k, v.copy())
        new.scenarios = list(self.scenarios)
        return new

    def save_rows(self, idx: np.ndarray) -> dict:
        """Plants ``idx``'s rows of every per-plant array (restore_rows puts them back)."""
        return {k: v[idx].copy() for k, v in vars(self).items()
                if isinstance(v, np.ndarray) and v.ndim and v.shape[0] == self.n}

    def restore_rows(self, idx: np.ndarray, saved: dict) -> None:
        for k, rows in saved.items():
            getattr(self, k)[idx] = rows

    # ------------------------------------------------------------------ reset
    def prepare(self, scenario, damaging: int | None = None) -> tuple:
        """Everything a reset of one plant with ``scenario`` needs, checked, without touching any
        plant (a batched reset prepares every plant before it resets the first: all or nothing).
        ``damaging``: the flight's "damaging if left alone" label when the caller knows it."""
        values = scenario.parameter_values(self.base_params)
        p = PlantParameters(values)
        if not np.array_equal(p.glob, self.gp):
            raise ValueError("a scenario may only change per-actuator parameters (tolerances); the global "
                             "parameters must equal the environment's")
        if damaging is None:
            damaging = 0 if scenario.omf is None else DAMAGING_UNKNOWN
        elif isinstance(damaging, (bool, np.bool_)):
            damaging = int(damaging)
        elif not (isinstance(damaging, (int, np.integer)) and damaging in (-1, 0, 1)):
            raise ValueError(f"damaging must be a bool or -1 (unknown), 0, 1, got {damaging!r}")
        if scenario.omf is None and damaging == 1:
            raise ValueError("damaging = 1 for a healthy flight (no OMF): a healthy flight is never damaging")
        x, d = p.initial_state()
        cmd = np.asarray(scenario.command_deg(self.frame_s), dtype=np.float64)
        hm = np.asarray(scenario.hinge_moment_inlbf(self.frame_s), dtype=np.float64)
        return scenario, p, x, d, cmd, hm, int(damaging)

    def reset_plant(self, i: int, scenario, damaging: int | None = None) -> None:
        self.reset_prepared(i, self.prepare(scenario, damaging))

    def reset_prepared(self, i: int, prepared: tuple) -> None:
        """Reset plant i from ``prepare``'s output and run the first computer frame."""
        scenario, p, x, d, cmd, hm, damaging = prepared
        self.x[i], self.d[i], self.lp[i] = x, d, p.lane
        self.fat[i] = F.kernel_rainflow_states(self.fat.shape[2] - F.STATE_HEADER)
        omf = scenario.omf
        if omf is not None:
            omf.write(self.d[i])
        self.scenarios[i] = scenario
        self.n_frames[i] = scenario.n_frames(self.frame_s)
        n_in = len(cmd)
        if n_in > self.cmd_pad.shape[1]:
            grow = np.zeros((self.n, n_in - self.cmd_pad.shape[1]))
            self.cmd_pad = np.concatenate([self.cmd_pad, grow], axis=1)
            self.hm_pad = np.concatenate([self.hm_pad, grow], axis=1)
        self.last_input[i] = n_in - 1
        self.cmd_pad[i, :n_in] = cmd
        self.hm_pad[i, :n_in] = hm
        o = scenario.omf
        self.omf_onset_s[i] = np.inf if o is None else float(o.onset_s)
        self.omf_lane[i] = 0 if o is None else int(o.lane)
        self.omf_kind[i] = 0 if o is None else FL.FAILURE_TYPES[o.kind]
        self.omf_frequency_hz[i] = 0.0 if o is None else float(o.frequency_hz)
        self.omf_amplitude[i] = 0.0 if o is None else float(o.amplitude)
        self.damaging[i] = damaging
        self.diverged_state[i] = -1
        nz = scenario.noise
        row = self.noise[i]
        row[L.NZ_LVDT_STD], row[L.NZ_LVDT_QUANTUM] = nz.lvdt_noise_in, nz.lvdt_quantum_in
        row[L.NZ_PRESSURE_STD], row[L.NZ_PRESSURE_QUANTUM] = nz.pressure_noise_psi, nz.pressure_quantum_psi
        row[L.NZ_CURRENT_STD] = nz.current_noise_ma
        self.seeds[i] = np.uint64(scenario.seed)
        self.terms[i] = 0.0
        self.d_used[i] = 0.0
        self.frame[i] = 0
        self.damage_prev[i] = 0.0
        self.damage_now[i] = 0.0
        self.passivated_at[i] = -1.0
        self.detection_time[i] = np.inf
        self.history[i] = 0.0
        # one computer frame of history before the first decision: the window starts filled with it
        self._fill_inputs(i)  # frame 0
        bad = self._run(np.array([i]), frames=1)
        if bad.size:
            from .simulate import PlantDivergedError
            s = int(self.status[i])
            raise PlantDivergedError(f"plant {i} diverged in the first frame of its flight: state "
                                     f"{L.STATE_NAMES[s]!r} = {self.x[i, s]:.6g} (scenario seed {scenario.seed})")
        feat = np.zeros((1, 1, N_FEATURES))
        sl = slice(i, i + 1)
        observe_batch(self.out[sl], self.d[sl], self.noise[sl], self.seeds[sl], np.zeros(1, dtype=np.int64), 1, feat)
        self.history[i, :] = feat[0, 0]
        self.frame[i] = 1
        if not self.ready:
            self.ready = all(sc is not None for sc in self.scenarios)

    # ------------------------------------------------------------------ stepping
    def _fill_inputs(self, i: int) -> None:
        """Plant i's inputs for its next decision period (from its current frame)."""
        sl = slice(i, i + 1)
        _gather_inputs(self.cmd_pad[sl], self.hm_pad[sl], self.frame[sl], self.last_input[sl], self.cmd[sl],
                       self.hm[sl])

    def _run(self, idx: np.ndarray, frames: int) -> np.ndarray:
        """Advance plants ``idx`` by ``frames`` frames; returns the plants that diverged (each stopped
        where its state became non-finite or left its physical range, ``status`` naming the state)."""
        if frames == self.decision_frames and idx.size == self.n:
            self._advance(self.x, self.d, self.lp, self.gp, self.fat, self.fat_model, self.cmd, self.hm,
                          self.dx, self.aux, self.work, self.out, self.nsub, self.status)
            return np.flatnonzero(self.status >= 0)
        # a subset or a partial window: the same kernel on copies of those rows
        sl = (idx,)
        x, d, fat = self.x[sl], self.d[sl], self.fat[sl]
        out = np.zeros((idx.size, frames, L.N_SIG))
        status = np.zeros(idx.size, dtype=np.int64)
        K.advance_batch_serial(x, d, self.lp[sl], self.gp, fat, self.fat_model,
                               np.ascontiguousarray(self.cmd[sl][:, :frames]),
                               np.ascontiguousarray(self.hm[sl][:, :frames]), self.dx[sl], self.aux[sl],
                               self.work[sl], out, self.nsub, status)
        self.x[sl], self.d[sl], self.fat[sl] = x, d, fat
        self.out[sl, :frames] = out
        self.status[sl] = status
        return idx[np.flatnonzero(status >= 0)]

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
            if passivation_verdict(int(self.omf_lane[i]), self.omf_onset_s[i], lane + 1, t) == DETECTION:
                if self.detection_time[i] == math.inf:
                    self.detection_time[i] = t
            else:  # the reward's false passivation: a lane that was healthy when passivated
                false_pass[i] = True
        return false_pass

    def step(self, actions: np.ndarray):
        """Advance every plant one decision period. Returns (reward, terminated, truncated) arrays;
        ``info(i)`` / ``info_arrays()`` describe the step afterwards. A plant that diverges ends only
        its own flight: truncated, reward 0, its observation and damage those of the step before,
        ``diverged_state`` naming the state; the others step on as if it had not."""
        if not self.ready:
            from gymnasium.error import ResetNeeded
            raise ResetNeeded("call reset() before step(): the environment has no flight yet")
        false_pass = self.apply_actions(actions)
        m, w = self.decision_frames, self.window_frames
        _gather_inputs(self.cmd_pad, self.hm_pad, self.frame, self.last_input, self.cmd, self.hm)
        bad = self._run(np.arange(self.n), m)
        if bad.size:
            self.diverged_state[bad] = self.status[bad]
            kept = (self.history[bad].copy(), self.damage_now[bad].copy(), self.damage_prev[bad].copy())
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
        if bad.size:
            self.damage_now[bad] = kept[1]
        _score(self.damage_now, self.damage_prev, self.budget, self.passivated_at, false_pass, self.frame,
               self.n_frames, rc.damage_weight, rc.false_passivation_penalty, rc.structure_penalty,
               rc.surface_lost_penalty, self.d_used, self.terms, rewards, terminated, truncated)
        if bad.size:
            self.history[bad], self.damage_prev[bad] = kept[0], kept[2]
            rewards[bad], self.terms[bad], self.d_used[bad] = 0.0, 0.0, 0.0
            terminated[bad], truncated[bad] = False, False
        _label_damaging(self.damaging, self.passivated_at, terminated, truncated, self.damage_now, self.budget)
        truncated[bad] = True
        return rewards, terminated, truncated

    def fly_kept(self, scenarios) -> "KeptFlights":
        """Plant i reset with ``scenarios[i]`` and every plant flown with both actuators kept (action
        0) until the longest flight has ended: the features the computer sees at every frame, the
        budget used after every decision step and the step where a plant diverged (the recorded
        keep-flights of ``train.detector.fly_keep`` and the reference flights of
        ``evaluate.model.omf_observability``). Every scenario is checked before any plant is reset."""
        scenarios = list(scenarios)
        if len(scenarios) != self.n:
            raise ValueError(f"scenarios: one per plant is needed, {self.n}; got {len(scenarios)}")
        prepared = [self.prepare(sc) for sc in scenarios]
        for i, p in enumerate(prepared):
            self.reset_prepared(i, p)
        m, n = self.decision_frames, self.n
        n_frames = self.n_frames.copy()
        steps = int(math.ceil((int(n_frames.max()) - 1) / m))
        features = np.zeros((n, 1 + steps * m, N_FEATURES))
        features[:, 0] = self.history[:, -1]
        budget_used = np.zeros((n, steps + 1))
        diverged_step = np.full(n, -1, dtype=np.int64)
        keep = np.zeros(n, dtype=np.int64)
        for k in range(steps):
            self.step(keep)
            features[:, 1 + k * m:1 + (k + 1) * m] = self.feats
            budget_used[:, k + 1] = self.damage_now.max(axis=1) / self.budget
            diverged_step[(self.diverged_state >= 0) & (diverged_step < 0)] = k
        return KeptFlights(features, budget_used, diverged_step, n_frames, self.frame_s, m)

    def _info_table(self, table: np.ndarray) -> np.ndarray:
        """Every plant's info values but the seed into ``table``, (n, len(INFO_KEYS) - 1) float64, in
        INFO_KEYS order."""
        _fill_info(self.frame, self.frame_s, self.decision_frames * self.frame_s, self.budget, self.damage_now,
                   self.d_used, self.terms, self.passivated_at, self.detection_time, self.omf_lane, self.omf_kind,
                   self.omf_onset_s, self.omf_frequency_hz, self.omf_amplitude, self.damaging, self.diverged_state,
                   table)
        return table

    def info_arrays(self) -> dict:
        """The info of every plant (INFO_KEYS, module doc), each an (n,) bool, int64 or float64 array
        (the float ones are columns of one fresh table: no copies): the vector envs' info."""
        table = self._info_table(np.empty((self.n, L.N_INFO)))
        out = {k: table[:, j] if t is float else table[:, j].astype(_DTYPES[t])
               for j, (k, t) in enumerate(INFO_KEYS[:-1])}
        out["scenario_seed"] = self.seeds.astype(np.int64)
        return out

    def info(self, i: int) -> dict:
        """Plant i's info: INFO_KEYS as Python bools, ints and floats (the single env's)."""
        return _info_dict(self._info_table(self._info)[i].tolist(), int(self.seeds[i]))

    def infos(self) -> list[dict]:
        """Every plant's ``info(i)``, from one table (SB3's per-env infos)."""
        table = self._info_table(self._info)
        return [_info_dict(row, int(seed)) for row, seed in zip(table.tolist(), self.seeds.tolist())]

    def outcome(self, i: int) -> dict:
        """Plant i's flight so far as an outcome record (hydro_env.outcome.OUTCOME_FIELDS): what
        its passivations were (detection, early, wrong lane, false), its budget used, its time."""
        lane = int(self.omf_lane[i])
        t_pass = tuple(None if t < 0 else float(t) for t in self.passivated_at[i])  # latched command times
        kind = None if lane == 0 else OMF_KIND_NAMES[int(self.omf_kind[i])]
        worst = float(self.damage_now[i].max())
        return flight_outcome(int(self.seeds[i]), kind, lane, float(self.omf_onset_s[i]),
                              float(self.omf_frequency_hz[i]), float(self.omf_amplitude[i]), t_pass,
                              worst / self.budget, float(self.frame[i] * self.frame_s))


@dataclass(frozen=True)
class KeptFlights:
    """Flights flown with both actuators kept (``PlantBatch.fly_kept``), one row per scenario."""

    features: np.ndarray  # (n, 1 + steps * decision_frames, N_FEATURES): physical units, frame j at t = j * frame_s
    budget_used: np.ndarray  # (n, steps + 1): worst rupture point's damage / budget after each step (0: after reset)
    diverged_step: np.ndarray  # (n,) int64: the first step whose frames are not a valid flight's; -1 never
    n_frames: np.ndarray  # (n,) int64: frames of each scenario's flight (the rows run on to the longest)
    frame_s: float  # computer frame period, s
    decision_frames: int  # frames per decision step

    def budget_by_frame(self) -> np.ndarray:
        """The budget used after each frame, (n, 1 + steps * decision_frames): a step's value at each of
        its frames (the damage is scored once per step)."""
        return np.concatenate([self.budget_used[:, :1], np.repeat(self.budget_used[:, 1:], self.decision_frames,
                                                                  axis=1)], axis=1)


def _info_dict(row: list, seed: int) -> dict:
    """One plant's info from its row of the info table (layout.I_*) and its scenario seed."""
    out = {k: t(v) for (k, t), v in zip(INFO_KEYS, row)}
    out["scenario_seed"] = seed
    return out


_DTYPES = {float: np.float64, int: np.int64, bool: np.bool_}


@njit(cache=True)
def _fill_info(frame, frame_s, step_s, budget, damage_now, d_used, terms, passivated_at, detection_time, omf_lane,
               omf_kind, omf_onset_s, omf_frequency_hz, omf_amplitude, damaging, diverged_state, out):
    """The info values of every plant (the info table's columns, layout.I_*: INFO_KEYS without
    scenario_seed) into out[i]."""
    for i in range(frame.shape[0]):
        t = frame[i] * frame_s
        worst = damage_now[i, 0]
        for r in range(1, L.N_FATIGUE):
            worst = max(worst, damage_now[i, r])
        p1 = passivated_at[i, 0] >= 0.0
        p2 = passivated_at[i, 1] >= 0.0
        lane = omf_lane[i]
        out[i, L.I_TIME] = t
        out[i, L.I_BUDGET] = budget
        out[i, L.I_BUDGET_USED] = worst / budget
        out[i, L.I_DAMAGE_RATE] = d_used[i] * budget / step_s
        for r in range(L.N_FATIGUE):
            out[i, L.I_DAMAGE + r] = damage_now[i, r]
        for r in range(L.N_REWARD_TERMS):
            out[i, L.I_REWARD + r] = terms[i, r]
        out[i, L.I_PASSIVATED] = p1
        out[i, L.I_PASSIVATED + 1] = p2
        out[i, L.I_DETECTION_TIME] = detection_time[i]
        out[i, L.I_CORRECT_ISOLATION] = (lane == 1 and p1 and not p2) or (lane == 2 and p2 and not p1)
        out[i, L.I_OMF_PRESENT] = lane > 0
        out[i, L.I_OMF_ACTIVE] = t >= omf_onset_s[i]
        out[i, L.I_OMF_LANE] = lane
        out[i, L.I_OMF_KIND] = omf_kind[i]
        out[i, L.I_OMF_ONSET] = omf_onset_s[i]
        out[i, L.I_OMF_FREQUENCY] = omf_frequency_hz[i]
        out[i, L.I_OMF_AMPLITUDE] = omf_amplitude[i]
        out[i, L.I_DAMAGING] = damaging[i]
        out[i, L.I_DIVERGED] = diverged_state[i] >= 0
        out[i, L.I_DIVERGED_STATE] = diverged_state[i]


@njit(cache=True)
def _label_damaging(damaging, passivated_at, terminated, truncated, damage_now, budget):
    """The "damaging if left alone" label, where it was unknown and the flight shows it: a flight
    nobody passivated that spent its budget (1) or reached its end without spending it (0)."""
    for i in range(damaging.shape[0]):
        if damaging[i] != -1 or passivated_at[i, 0] >= 0.0 or passivated_at[i, 1] >= 0.0:
            continue
        worst = damage_now[i, 0]
        for r in range(1, damage_now.shape[1]):
            worst = max(worst, damage_now[i, r])
        if worst / budget >= 1.0:
            damaging[i] = 1
        elif truncated[i]:
            damaging[i] = 0
