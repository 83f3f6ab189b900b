"""Run the closed-loop plant (no agent) from command and hinge-moment histories.

>>> from hydro_env import simulate, PlantParameters
>>> res = simulate(PlantParameters(), command_deg=15.0, duration_s=0.1)
>>> res["surface_deg"].shape
(5001,)
"""
from __future__ import annotations

from typing import Callable, Mapping

import numpy as np

from .params import PlantParameters
from .plant import kernel as K
from .plant import layout as L

SIGNALS = {
    "time_s": K.SIG_TIME,
    "surface_deg": K.SIG_SURFACE_DEG,
    "command_deg": K.SIG_COMMAND_DEG,
    "ram_position_in_1": K.SIG_RAM, "ram_position_in_2": K.SIG_RAM + 1,
    "ram_command_in_1": K.SIG_RAM_CMD, "ram_command_in_2": K.SIG_RAM_CMD + 1,
    "lvdt_in_1": K.SIG_LVDT, "lvdt_in_2": K.SIG_LVDT + 1,
    "chamber1_pressure_psi_1": K.SIG_P1, "chamber1_pressure_psi_2": K.SIG_P1 + 1,
    "chamber2_pressure_psi_1": K.SIG_P2, "chamber2_pressure_psi_2": K.SIG_P2 + 1,
    "spool_position_in_1": K.SIG_SPOOL, "spool_position_in_2": K.SIG_SPOOL + 1,
    "servo_current_ma_1": K.SIG_CURRENT, "servo_current_ma_2": K.SIG_CURRENT + 1,
    "commanded_current_ma_1": K.SIG_DAC, "commanded_current_ma_2": K.SIG_DAC + 1,
    "load_lbf_1": K.SIG_LOAD, "load_lbf_2": K.SIG_LOAD + 1,
    "force_fight_lbf": K.SIG_FORCE_FIGHT,
    "supply_flow_in3_s_1": K.SIG_SUPPLY_FLOW, "supply_flow_in3_s_2": K.SIG_SUPPLY_FLOW + 1,
    "inlet_line_pressure_psi_1": K.SIG_INLET_P, "inlet_line_pressure_psi_2": K.SIG_INLET_P + 1,
    "return_line_pressure_psi_1": K.SIG_RETURN_P, "return_line_pressure_psi_2": K.SIG_RETURN_P + 1,
    "supply_pressure_psi_1": K.SIG_SUPPLY_P, "supply_pressure_psi_2": K.SIG_SUPPLY_P + 1,
    "spar_deg": K.SIG_SPAR_DEG,
}
assert len(SIGNALS) == K.N_SIG


class PlantDivergedError(FloatingPointError):
    """The integration produced a non-finite state."""


class SimulationResult(Mapping):
    """Named signal histories (numpy arrays), one sample every ``decimation`` sub-steps."""

    def __init__(self, table: np.ndarray, final_state: np.ndarray, final_memory: np.ndarray):
        self.table = table
        self.final_state = final_state
        self.final_memory = final_memory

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
             decimation: int = 2, state=None) -> SimulationResult:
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
    """
    p = PlantParameters() if params is None else params
    if not (isinstance(decimation, (int, np.integer)) and decimation >= 1):
        raise ValueError(f"decimation must be an integer >= 1, got {decimation!r}")
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be a positive finite number, got {duration_s!r}")
    ts = p.glob[L.GP_FRAME_PERIOD]
    n_frames = int(round(duration_s / ts))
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
    nsub = int(p.glob[L.GP_SUBSTEPS])
    n_rows = (n_frames * nsub + decimation - 1) // decimation
    out = np.zeros((n_rows, K.N_SIG))
    dx, aux, work = K.new_work()
    status, rows = K.advance_frames(x, d, p.lane, p.glob, p.kin, cmd, hm, dx, aux, work, out, decimation, 0)
    if status >= 0:
        frame = int(d[L.D_FRAME])
        raise PlantDivergedError(f"plant diverged: state {L.STATE_NAMES[status]!r} became non-finite at "
                                 f"t = {frame * ts:.4f} s (frame {frame})")
    return SimulationResult(out[:rows], x, d)
