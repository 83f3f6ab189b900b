"""The OMF record (thesis 4.3): one oscillatory malfunction of one actuator, its limits, and how it
is written into the plant's memory (hydro_env.plant.failures injects it)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..checks import Checked, choice, integer, number
from ..plant import failures as FL
from ..plant import layout as L

MAX_OMF_FREQUENCY_HZ = 250.0  # Nyquist of the 500 Hz computer frame
MAX_OMF_AMPLITUDE = {"electrical_solid": 1000.0, "electrical_liquid": 1000.0,  # mA
                     "lvdt_solid": 2.0, "lvdt_liquid": 2.0,  # in (about the stroke)
                     "spring_rupture": 1000.0}  # unused by the plant
OMF_KINDS = tuple(k for k in FL.FAILURE_TYPES if k != "none")
WAVEFORMS = tuple(FL.WAVEFORMS)


@dataclass(frozen=True)
class OMF(Checked):
    """One oscillatory malfunction (hydro_env.plant.failures): ``kind`` one of :data:`OMF_KINDS`;
    ``lane`` 1 or 2; ``onset_s``; ``frequency_hz`` in (0, 250] Hz; ``amplitude`` in mA (electrical)
    or in (LVDT) up to ``MAX_OMF_AMPLITUDE[kind]``, unused for a spring rupture; ``waveform`` one
    of :data:`WAVEFORMS`; ``phase_rad`` within +-2 pi. Checked and normalised on construction (the
    one check of an OMF: :meth:`within` adds the onset against a flight's duration); JSON-plain
    through :meth:`to_dict` / :meth:`from_dict`, where every field but ``phase_rad`` is required."""

    kind: str
    lane: int = 1
    onset_s: float = 0.0
    frequency_hz: float = 1.0
    amplitude: float = 100.0
    waveform: str = "square"
    phase_rad: float = 0.0

    _WHERE = "OMF"
    _REQUIRED = ("kind", "lane", "onset_s", "frequency_hz", "amplitude", "waveform")  # a dict's: all but the phase

    def _check(self, where: str) -> None:
        kind = choice(f"{where}.kind", self.kind, OMF_KINDS)
        unit = "mA" if kind.startswith("electrical") else "in"
        checked = {
            "lane": integer(f"{where}.lane", self.lane, 1, 2),
            "onset_s": number(f"{where}.onset_s", self.onset_s, 0.0),
            "frequency_hz": number(f"{where}.frequency_hz", self.frequency_hz, 0.0, MAX_OMF_FREQUENCY_HZ,
                                   lo_open=True),
            "amplitude": number(f"{where}.amplitude ({unit})", self.amplitude, 0.0, MAX_OMF_AMPLITUDE[kind]),
            "waveform": choice(f"{where}.waveform", self.waveform, WAVEFORMS),
            "phase_rad": number(f"{where}.phase_rad", self.phase_rad, -2 * math.pi, 2 * math.pi),
        }
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    def within(self, duration_s: float, where: str = "OMF") -> "OMF":
        """This OMF if its onset lies within a flight of ``duration_s``, else ValueError."""
        number(f"{where}.onset_s", self.onset_s, 0.0, duration_s)
        return self

    def write(self, d: np.ndarray) -> None:
        j = L.D_LANE0 + (self.lane - 1) * L.N_LANE_DISC
        d[j + L.DL_FAIL_TYPE] = FL.FAILURE_TYPES[self.kind]
        d[j + L.DL_FAIL_ONSET] = self.onset_s
        d[j + L.DL_FAIL_FREQ] = self.frequency_hz
        d[j + L.DL_FAIL_AMP] = self.amplitude
        d[j + L.DL_FAIL_WAVE] = FL.WAVEFORMS[self.waveform]
        d[j + L.DL_FAIL_PHASE] = self.phase_rad
