"""What the flight-control computer sees, for a whole batch in one numba call.

Sensor noise is drawn from a counter-based generator (splitmix64 of the scenario seed, the frame
and the channel, then Box-Muller), so a plant's noise depends only on its scenario and the frame:
the same in a batch of one and in a batch of 64, with no generator state to carry or share
between threads. Quantisation rounds to the scenario's quanta (hydro_env.scenarios.SensorNoise).
"""
import math

import numpy as np
from numba import njit

from .plant import layout as L

# the noise channels of standard_normal, per lane (lane 1 at the channel, lane 2 at channel + 1):
# part of each sensor's noise stream, fixed like the seed (a new number here is new noise)
CH_LVDT, CH_P1, CH_P2, CH_CURRENT = 0, 2, 4, 6


@njit(cache=True, error_model="numpy", inline="always")
def _splitmix64(z):
    z = (z + np.uint64(0x9E3779B97F4A7C15))
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True, error_model="numpy")
def standard_normal(seed, frame, channel):
    """A standard normal number that is a pure function of (seed, frame, channel)."""
    h = _splitmix64(np.uint64(seed) ^ _splitmix64(np.uint64(frame) * np.uint64(16) + np.uint64(channel)))
    u1 = ((h >> np.uint64(11)) + np.uint64(1)) * (1.0 / 9007199254740993.0)  # (0, 1]
    h2 = _splitmix64(h)
    u2 = (h2 >> np.uint64(11)) * (1.0 / 9007199254740992.0)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True, error_model="numpy", inline="always")
def _sense(value, std, quantum, seed, frame, channel):
    if std > 0.0:
        value += std * standard_normal(seed, frame, channel)
    if quantum > 0.0:
        value = quantum * np.round(value / quantum)
    return value


@njit(cache=True, error_model="numpy")
def observe_batch(out, d, noise, seeds, frame0, frames, feats):
    """feats[i, k] = the features (layout.F_*, unscaled) of recorded frame k of plant i: LVDT
    samples, P1 - P2 (each pressure sensed), commanded currents, surface command, modes. ``noise``
    is each plant's sensor noise (layout.NZ_*)."""
    for i in range(out.shape[0]):
        for k in range(frames):
            fr = frame0[i] + k
            row = out[i, k]
            for lane in range(2):
                feats[i, k, L.F_LVDT + lane] = _sense(row[L.SIG_LVDT + lane], noise[i, L.NZ_LVDT_STD],
                                                      noise[i, L.NZ_LVDT_QUANTUM], seeds[i], fr, CH_LVDT + lane)
                p1 = _sense(row[L.SIG_P1 + lane], noise[i, L.NZ_PRESSURE_STD], noise[i, L.NZ_PRESSURE_QUANTUM],
                            seeds[i], fr, CH_P1 + lane)
                p2 = _sense(row[L.SIG_P2 + lane], noise[i, L.NZ_PRESSURE_STD], noise[i, L.NZ_PRESSURE_QUANTUM],
                            seeds[i], fr, CH_P2 + lane)
                feats[i, k, L.F_DELTA_P + lane] = p1 - p2
                feats[i, k, L.F_CURRENT_CMD + lane] = _sense(row[L.SIG_DAC + lane], noise[i, L.NZ_CURRENT_STD], 0.0,
                                                             seeds[i], fr, CH_CURRENT + lane)
                feats[i, k, L.F_MODE + lane] = 1.0 \
                    if d[i, L.D_LANE0 + lane * L.N_LANE_DISC + L.DL_PASSIVATED_AT] >= 0.0 else 0.0
            feats[i, k, L.F_SURFACE_CMD] = row[L.SIG_COMMAND_DEG]
