"""What the flight-control computer sees, for a whole batch in one numba call.

Sensor noise is drawn from a counter-based generator (splitmix64 of the scenario seed, the frame
and the channel, then Box-Muller), so a plant's noise depends only on its scenario and the frame:
the same in a batch of one and in a batch of 64, with no generator state to carry or share
between threads. Quantisation rounds to the scenario's quanta (hydro_env.scenarios.SensorNoise).
"""
import math

import numpy as np
from numba import njit

from .plant import kernel as K
from .plant import layout as L

N_FEATURES = 9
NOISE_LVDT_STD, NOISE_LVDT_Q, NOISE_P_STD, NOISE_P_Q, NOISE_I_STD = range(5)
N_NOISE = 5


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
    """feats[i, k] = the 9 features of recorded frame k of plant i (env_core.FEATURES, unscaled):
    LVDT samples, P1 - P2 (each pressure sensed), commanded currents, surface command, modes."""
    for i in range(out.shape[0]):
        for k in range(frames):
            fr = frame0[i] + k
            row = out[i, k]
            for lane in range(2):
                feats[i, k, lane] = _sense(row[K.SIG_LVDT + lane], noise[i, NOISE_LVDT_STD], noise[i, NOISE_LVDT_Q],
                                           seeds[i], fr, lane)
                p1 = _sense(row[K.SIG_P1 + lane], noise[i, NOISE_P_STD], noise[i, NOISE_P_Q], seeds[i], fr, 2 + lane)
                p2 = _sense(row[K.SIG_P2 + lane], noise[i, NOISE_P_STD], noise[i, NOISE_P_Q], seeds[i], fr, 4 + lane)
                feats[i, k, 2 + lane] = p1 - p2
                feats[i, k, 4 + lane] = _sense(row[K.SIG_DAC + lane], noise[i, NOISE_I_STD], 0.0, seeds[i], fr,
                                               6 + lane)
                feats[i, k, 7 + lane] = 1.0 if d[i, L.D_LANE0 + lane * L.N_LANE_DISC + L.DL_PASSIVATED_AT] >= 0.0 \
                    else 0.0
            feats[i, k, 6] = row[K.SIG_COMMAND_DEG]
