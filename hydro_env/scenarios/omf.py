"""The OMF record (thesis 4.3): one oscillatory malfunction of one actuator, its limits, and how it
is written into the plant's memory (hydro_env.plant.failures injects it)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..checks import integer, number
from ..plant import failures as FL
from ..plant import layout as L

MAX_OMF_FREQUENCY_HZ = 250.0  # Nyquist of the 500 Hz computer frame
MAX_OMF_AMPLITUDE = {"electrical_solid": 1000.0, "electrical_liquid": 1000.0,  # mA
                     "lvdt_solid": 2.0, "lvdt_liquid": 2.0,  # in (about the stroke)
                     "spring_rupture": 1000.0}  # unused by the plant
OMF_KINDS = tuple(k for k in FL.FAILURE_TYPES if k != "none")
WAVEFORMS = tuple(FL.WAVEFORMS)


@dataclass(frozen=True)
class OMF:
    """One oscillatory malfunction (hydro_env.plant.failures): ``kind`` in
    electrical_solid | electrical_liquid | lvdt_solid | lvdt_liquid | spring_rupture; ``lane`` 1 or 2;
    ``amplitude`` in mA (electrical) or in (LVDT), unused for a spring rupture."""

    kind: str
    lane: int = 1
    onset_s: float = 0.0
    frequency_hz: float = 1.0
    amplitude: float = 100.0
    waveform: str = "square"
    phase_rad: float = 0.0

    def __post_init__(self):
        kinds = sorted(k for k in FL.FAILURE_TYPES if k != "none")
        if not isinstance(self.kind, str) or self.kind not in kinds:
            raise ValueError(f"OMF kind {self.kind!r} unknown; allowed: {kinds}")
        integer("OMF lane", self.lane, 1, 2)
        if not isinstance(self.waveform, str) or self.waveform not in FL.WAVEFORMS:
            raise ValueError(f"OMF waveform {self.waveform!r} unknown; allowed: {sorted(FL.WAVEFORMS)}")
        number("OMF onset_s", self.onset_s, 0.0)
        number("OMF frequency_hz", self.frequency_hz, 0.0, lo_open=True)
        number("OMF amplitude", self.amplitude, 0.0)
        number("OMF phase_rad", self.phase_rad)

    def write(self, d: np.ndarray) -> None:
        j = L.D_LANE0 + (self.lane - 1) * L.N_LANE_DISC
        d[j + L.DL_FAIL_TYPE] = FL.FAILURE_TYPES[self.kind]
        d[j + L.DL_FAIL_ONSET] = self.onset_s
        d[j + L.DL_FAIL_FREQ] = self.frequency_hz
        d[j + L.DL_FAIL_AMP] = self.amplitude
        d[j + L.DL_FAIL_WAVE] = FL.WAVEFORMS[self.waveform]
        d[j + L.DL_FAIL_PHASE] = self.phase_rad
