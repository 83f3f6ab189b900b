"""The one interface every monitor and every trained policy satisfies, so the benchmark treats them alike.

A monitor is a plain Python object with

* ``name``: a short, unique string (the leaderboard row);
* ``reset(seed=None)``: called at the start of every flight (``seed`` is the scenario's seed, for
  monitors that randomise anything); it must clear all history;
* ``act(obs) -> int``: called once per environment step with the observation the flight-control
  computer sees (``HydroOMF/ElevatorOMF-v0``'s observation vector) and returning the action:
  0 keep, 1 passivate actuator 1, 2 passivate actuator 2 (passivation is latched by the plant).

A monitor sees only the observation: it imports nothing from ``hydro_env.plant``. ``frames(obs)``
turns the observation back into physical units, one row per 2 ms computer frame (oldest first),
with the columns named in ``FEATURES``.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from hydro_env.env_core import FEATURE_SCALE, FEATURES

FRAME_PERIOD_S = 0.002
COL = {name: i for i, name in enumerate(FEATURES)}
LVDT = (COL["lvdt_in_1"], COL["lvdt_in_2"])  # ram position as the ADC samples it, in
DELTA_P = (COL["delta_p_psi_1"], COL["delta_p_psi_2"])  # chamber pressure difference P1 - P2, psi
CURRENT = (COL["current_cmd_ma_1"], COL["current_cmd_ma_2"])  # servo current the computer commands, mA
COMMAND = COL["surface_cmd_deg"]  # surface command after the rate limiter, deg
MODE = (COL["mode_1"], COL["mode_2"])  # 1 once passivated


@runtime_checkable
class Monitor(Protocol):
    name: str

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, obs: np.ndarray) -> int: ...


def frames(obs: np.ndarray) -> np.ndarray:
    """(window_frames, 9) physical values from an observation vector."""
    o = np.asarray(obs, dtype=np.float64)
    return o.reshape(-1, len(FEATURES)) * FEATURE_SCALE


class KeepMonitor:
    """Never passivates: the reference that tells which OMFs are damaging when left alone."""

    name = "keep"

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, obs: np.ndarray) -> int:
        return 0
