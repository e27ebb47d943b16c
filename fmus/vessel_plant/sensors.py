"""Position and heading sensors with sample counters (paper Sec. 3, multirate).

Sample instants are on an integer grid: sample k (k = 1, 2, ...) of a sensor at rate
f_s (Hz) is taken at t_k = k / f_s exactly (computed from the integer k, never by
accumulation). The plant integrator stops at every t_k, so the sample sees the true
state at t_k, whatever the communication step. A sample is delivered unless the
sensor's dropout input is true during the communication step that contains t_k; a
delivered sample increments the counter by exactly one and is held until the next one.
Over (0, T] the counter therefore reaches floor(T f_s) without dropouts
(5 Hz, 100 s -> 500). Before the first sample the held value is the truth at t = 0.

Noise: Gaussian white, std ``pos.std`` (north and east, independent) and ``head.std``;
the noise of sample k is row k of a counter-based stream (rng.py). The heading is
wrapped to (-pi, pi]. ``pos.offset.n/e`` adds a fault to every delivered position fix.
"""
from __future__ import annotations

from .rng import KeyedNormal


class Sensor:
    """A sensor's parameters and noise stream; its state (next sample k, samples delivered, the held
    value) is the plant's (model.py: the kernel's state record)."""

    def __init__(self, rate: float, std: float, width: int, seed: int, stream: int):
        self.rate = float(rate)  # Hz
        self.std = float(std)  # m or rad
        self.width = int(width)  # values per sample
        self.noise = KeyedNormal(seed, stream, width)

    def time_of(self, k: int) -> float:
        return k / self.rate
