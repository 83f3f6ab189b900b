"""hydro-omf: a twin electro-hydraulic actuator elevator (Constantino, ITA 2010) for OMF monitoring."""
from .params import (PlantParameters, calibrated, parameter_set, thesis_force_fight,  # noqa: F401
                     thesis_nominal)
from .simulate import OMF, SIGNALS, PlantDivergedError, SimulationResult, simulate  # noqa: F401

__version__ = "0.1.0"
