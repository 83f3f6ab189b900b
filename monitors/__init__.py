"""Rule-based OMF monitors (docs/monitors.md): analytical-redundancy residual + oscillation counter
(Goupil 2010/2011, Lavigne et al. 2011), amplitude per frequency band with exceedance counters
(Boeing US 2009/0048689 A1, US 9,213,323), force fight from the pressures, a sliding-DFT bank, and a
fusion of force-fight amplitude, residual counter and a three-symptom isolation vote.
Each satisfies :class:`monitors.base.Monitor`; ``BUILTIN`` maps their names to their classes."""
from .band_amplitude import BandAmplitudeMonitor
from .base import KeepMonitor, Monitor
from .force_fight import ForceFightMonitor
from .fusion import FusionMonitor
from .residual import ResidualMonitor
from .spectral import SpectralMonitor

BUILTIN = {cls.name: cls for cls in (ResidualMonitor, BandAmplitudeMonitor, ForceFightMonitor, SpectralMonitor,
                                     FusionMonitor)}

__all__ = ["BUILTIN", "BandAmplitudeMonitor", "ForceFightMonitor", "FusionMonitor", "KeepMonitor", "Monitor",
           "ResidualMonitor", "SpectralMonitor"]
