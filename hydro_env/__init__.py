"""hydro-omf: a twin electro-hydraulic actuator elevator (Constantino, ITA 2010) for OMF monitoring."""
from . import _numba_cache

_numba_cache.install()  # before any compiled function is defined: the cache follows the whole package

from .params import (PlantParameters, calibrated, parameter_set, thesis_force_fight,  # noqa: F401
                     thesis_nominal)
from .simulate import OMF, SIGNALS, PlantDivergedError, SimulationResult, simulate  # noqa: F401

__version__ = "0.1.0"

import gymnasium as _gym

from .config import EnvConfig, RewardConfig  # noqa: F401,E402  (the env's settings)
from .env import flight_steps  # noqa: E402
from .env_core import INFO_KEYS, OMF_KIND_NAMES, STATE_NAMES  # noqa: F401,E402  (the info's tables)
from .scenarios import ScenarioGenerator as _Generator  # noqa: E402

ENV_ID = "HydroOMF/ElevatorOMF-v0"
# every flight of the default generator has the same length: 10 s = 500 steps of 20 ms
MAX_EPISODE_STEPS = flight_steps(_Generator().duration_s)
if ENV_ID not in _gym.registry:
    _gym.register(id=ENV_ID, entry_point="hydro_env.env:ElevatorOMFEnv",
                  vector_entry_point="hydro_env.vector_env:ElevatorOMFVectorEnv", max_episode_steps=MAX_EPISODE_STEPS)
