"""Run the closed-loop plant (no agent) from command and hinge-moment histories.

>>> from hydro_env import simulate, PlantParameters
>>> res = simulate(PlantParameters(), command_deg=15.0, duration_s=0.1)
>>> res["surface_deg"].shape
(5001,)
"""
from __future__ import annotations

from typing import Callable, Mapping, Sequence

import numpy as np

from . import fatigue as F
from .checks import MAX_DURATION_S, integer, number
from .params import PlantParameters
from .plant import kernel as K
from .plant import layout as L
from .scenarios.omf import OMF

MAX_RECORDED_VALUES = 250_000_000  # samples x signals a simulate() call may record (2 GB of float64)
SIGNALS = {
    "time_s": L.SIG_TIME,
    "surface_deg": L.SIG_SURFACE_DEG,
    "command_deg": L.SIG_COMMAND_DEG,
    "ram_position_in_1": L.SIG_RAM, "ram_position_in_2": L.SIG_RAM + 1,
    "ram_command_in_1": L.SIG_RAM_CMD, "ram_command_in_2": L.SIG_RAM_CMD + 1,
    "lvdt_in_1": L.SIG_LVDT, "lvdt_in_2": L.SIG_LVDT + 1,
    "chamber1_pressure_psi_1": L.SIG_P1, "chamber1_pressure_psi_2": L.SIG_P1 + 1,
    "chamber2_pressure_psi_1": L.SIG_P2, "chamber2_pressure_psi_2": L.SIG_P2 + 1,
    "spool_position_in_1": L.SIG_SPOOL, "spool_position_in_2": L.SIG_SPOOL + 1,
    "servo_current_ma_1": L.SIG_CURRENT, "servo_current_ma_2": L.SIG_CURRENT + 1,
    "commanded_current_ma_1": L.SIG_DAC, "commanded_current_ma_2": L.SIG_DAC + 1,
    "load_lbf_1": L.SIG_LOAD, "load_lbf_2": L.SIG_LOAD + 1,
    "force_fight_lbf": L.SIG_FORCE_FIGHT,
    "supply_flow_in3_s_1": L.SIG_SUPPLY_FLOW, "supply_flow_in3_s_2": L.SIG_SUPPLY_FLOW + 1,
    "inlet_line_pressure_psi_1": L.SIG_INLET_P, "inlet_line_pressure_psi_2": L.SIG_INLET_P + 1,
    "return_line_pressure_psi_1": L.SIG_RETURN_P, "return_line_pressure_psi_2": L.SIG_RETURN_P + 1,
    "supply_pressure_psi_1": L.SIG_SUPPLY_P, "supply_pressure_psi_2": L.SIG_SUPPLY_P + 1,
    "spar_deg": L.SIG_SPAR_DEG,
    "coil_current_ma_1": L.SIG_COIL_CURRENT, "coil_current_ma_2": L.SIG_COIL_CURRENT + 1,
    "mode_select_1": L.SIG_MODE, "mode_select_2": L.SIG_MODE + 1,
    "lvdt_sensor_in_1": L.SIG_LVDT_SENSOR, "lvdt_sensor_in_2": L.SIG_LVDT_SENSOR + 1,
}
assert len(SIGNALS) == L.N_SIG


class PlantDivergedError(FloatingPointError):
    """The integration produced a non-finite state."""


class SimulationResult(Mapping):
    """Named signal histories (numpy arrays), one sample every ``decimation`` sub-steps."""

    def __init__(self, table: np.ndarray, final_state: np.ndarray, final_memory: np.ndarray,
                 fatigue_state: np.ndarray | None = None, fatigue_models: np.ndarray | None = None):
        self.table = table
        self.final_state = final_state
        self.final_memory = final_memory
        self.fatigue_state = fatigue_state
        self.fatigue_models = fatigue_models

    def damage(self, close_residue: bool = False) -> dict[str, float]:
        """Miner damage (scatter factor included) so far at each rupture point: keys rod_1, lug_1,
        rod_2, lug_2. ``close_residue`` also counts the open half cycles (end of flight), on a copy."""
        if self.fatigue_state is None:
            raise ValueError("this run did not track fatigue (simulate(..., fatigue=True))")
        st = self.fatigue_state.copy()
        if close_residue:
            for r in range(L.N_FATIGUE):
                F.rainflow_close_residue(st[r], self.fatigue_models[r])
        names = ("rod_1", "lug_1", "rod_2", "lug_2")
        return {n: float(st[r, F.S_DAMAGE]) for r, n in enumerate(names)}

    def fatigue_summary(self, budget: float = F.BUDGET_PER_FLIGHT, flight_time_s: float = F.FLIGHT_TIME_S):
        """Per rupture point: damage so far (residue closed), mean damage rate over the run (1/s),
        fraction of the flight's budget used so far, and the fraction a whole flight at that rate
        would use (thesis 4.3.1: 10 % of life per 1-hour flight, scatter factor 4 in the damage)."""
        dmg = self.damage(close_residue=True)
        duration = float(self.table[-1, L.SIG_TIME] - self.table[0, L.SIG_TIME]) if len(self.table) > 1 else 0.0
        out = {}
        for name, d in dmg.items():
            rate = d / duration if duration > 0 else 0.0
            out[name] = {"damage": d, "damage_rate_per_s": rate, "budget_used": F.budget_used(d, budget),
                         "flight_budget_used_at_this_rate": F.projected_budget_used(rate, budget, flight_time_s)}
        return out

    def __getitem__(self, name):
        if name not in SIGNALS:
            raise KeyError(f"unknown signal {name!r}; available: {sorted(SIGNALS)}")
        return self.table[:, SIGNALS[name]]

    def __iter__(self):
        return iter(SIGNALS)

    def __len__(self):
        return len(SIGNALS)


def _per_frame(value, n_frames: int, frame_period_s: float, name: str) -> np.ndarray:
    if callable(value):
        t = np.arange(n_frames) * frame_period_s
        arr = np.asarray(value(t), dtype=np.float64)
    else:
        arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n_frames, float(arr))
    if arr.shape != (n_frames,):
        raise ValueError(f"{name} must be a scalar, a callable of time or an array of {n_frames} values "
                         f"(one per {frame_period_s * 1e3:g} ms frame); got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values")
    return np.ascontiguousarray(arr)


def simulate(params: PlantParameters | None = None, command_deg: float | np.ndarray | Callable = 0.0,
             hinge_moment_inlbf: float | np.ndarray | Callable = 0.0, duration_s: float = 1.5,
             decimation: int = 2, state=None, failures: Sequence[OMF] = (),
             passivations: Mapping[int, float] | None = None, fatigue: bool = False) -> SimulationResult:
    """Closed-loop simulation of both lanes and the surface.

    Parameters
    ----------
    params : PlantParameters (default: thesis nominal set).
    command_deg : surface command (aircraft convention, + = trailing edge down), a scalar, a
        callable ``f(t_s) -> deg`` or an array with one value per 2 ms computer frame.
    hinge_moment_inlbf : aerodynamic hinge moment in the sign of eq 3.36 (a +15 deg command is
        opposed by a negative HM); scalar, callable or per-frame array.
    duration_s : simulated time, rounded to whole computer frames.
    decimation : record one sample every ``decimation`` sub-steps (>= 1).
    state : optional (x, d) pair to start from (e.g. ``result.final_state, result.final_memory``).
    failures : OMF objects (at most one per lane), written into the plant's memory.
    passivations : {lane: time_s}, the latched mode-select command to damped for that lane.
    fatigue : track the online rainflow / Miner damage at the four rupture points (``result.damage()``).
    """
    p = PlantParameters() if params is None else params
    if not (isinstance(decimation, (int, np.integer)) and decimation >= 1):
        raise ValueError(f"decimation must be an integer >= 1, got {decimation!r}")
    number("duration_s", duration_s, 0.0, MAX_DURATION_S, lo_open=True)
    ts = p.glob[L.GP_FRAME_PERIOD]
    n_frames = int(round(duration_s / ts))
    n_rows = (n_frames * int(p.glob[L.GP_SUBSTEPS]) + decimation - 1) // decimation
    if n_rows * L.N_SIG > MAX_RECORDED_VALUES:
        raise ValueError(f"simulate(duration_s={duration_s}, decimation={decimation}) would record {n_rows:,} samples "
                         f"x {L.N_SIG} signals ({n_rows * L.N_SIG * 8 / 1e9:.1f} GB); at most {MAX_RECORDED_VALUES:,} "
                         f"values: raise decimation (one sample every decimation sub-steps) or shorten duration_s")
    cmd = _per_frame(command_deg, n_frames, ts, "command_deg")
    hm = _per_frame(hinge_moment_inlbf, n_frames, ts, "hinge_moment_inlbf")
    if state is None:
        x, d = p.initial_state()
    else:
        x, d = (np.array(s, dtype=np.float64) for s in state)
        if x.shape != (L.N_STATE,) or d.shape != (L.N_DISC,):
            raise ValueError(f"state must be (x, d) with shapes ({L.N_STATE},), ({L.N_DISC},); "
                             f"got {x.shape}, {d.shape}")
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            raise ValueError(f"state: {L.STATE_NAMES[bad[0]]!r} is not finite ({x[bad[0]]})")
        if not np.all(np.isfinite(d)):
            raise ValueError("state: the discrete memory d contains non-finite values")
    lanes = [f.lane for f in failures]
    if len(set(lanes)) != len(lanes):
        raise ValueError("failures: at most one OMF per lane")
    for f in failures:
        if not isinstance(f, OMF):
            raise ValueError(f"failures must be OMF objects, got {f!r}")
        f.write(d)
    for lane, t_pass in (passivations or {}).items():
        integer("passivations: lane", lane, 1, 2)
        number(f"passivations: time for lane {lane} (s)", t_pass, 0.0)
        j = L.D_LANE0 + (lane - 1) * L.N_LANE_DISC + L.DL_PASSIVATED_AT
        if d[j] < 0:  # latched: an earlier passivation stands
            d[j] = float(t_pass)
    out = np.zeros((n_rows, L.N_SIG))
    dx, aux, work = K.new_work()
    if fatigue:
        fat, fat_model = F.kernel_rainflow_states(), F.kernel_damage_models()
    else:
        fat, fat_model = K.NO_FATIGUE
    status, rows = K.advance_frames(x, d, p.lane, p.glob, fat, fat_model, cmd, hm, dx, aux, work, out,
                                    decimation, 0)
    if status >= 0:
        frame = int(d[L.D_FRAME])
        raise PlantDivergedError(f"plant diverged: state {L.STATE_NAMES[status]!r} = {x[status]:.6g} became "
                                 f"non-finite or left its physical range at t = {frame * ts:.4f} s (frame {frame}); "
                                 "a smaller substep_s or a physical parameter set is needed")
    return SimulationResult(out[:rows], x, d, fat if fatigue else None, fat_model if fatigue else None)
