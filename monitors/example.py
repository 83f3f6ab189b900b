"""A complete user monitor in 20 lines (docs/monitors.md): the benchmark loads it as
``--monitors monitors.example:DeltaPOscillationMonitor``, exactly like a built-in one."""
import numpy as np

from monitors.base import DELTA_P, frames


class DeltaPOscillationMonitor:
    """Passivate the lane whose pressure difference keeps swinging by more than ``swing_psi``
    between consecutive 20 ms blocks for ``persist`` blocks in a row."""

    name = "example_dp_swing"

    def __init__(self, swing_psi: float = 2500.0, persist: int = 6):
        self.swing_psi, self.persist = swing_psi, persist

    def reset(self, seed=None):
        self.count = np.zeros(2, dtype=int)

    def act(self, obs):
        f = frames(obs)
        swing = np.array([np.ptp(f[:, DELTA_P[lane]]) for lane in range(2)])
        self.count = np.where(swing > self.swing_psi, self.count + 1, 0)
        lane = int(np.argmax(self.count))
        return lane + 1 if self.count[lane] >= self.persist else 0
