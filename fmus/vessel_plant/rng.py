"""Counter-based random numbers: the stream depends only on (seed, stream,
index), never on how a run is cut into communication steps.

Index k of a stream (a sensor sample number, an internal grid step) selects
row k of an endless table of standard normal rows. The table is produced in
blocks of ``BLOCK`` rows; block b comes from a fresh numpy Generator seeded by
``SeedSequence([seed, stream, b])`` (numpy's documented way to derive
independent streams). The cached block is a pure cache: recomputing it gives
the same numbers, so it may be mutated during a step that later fails.
"""
from __future__ import annotations

import numpy as np

BLOCK = 2048  # rows per block

# stream ids (documented in docs/fmus/vessel_plant_model.md)
STREAM_POS = 1  # position sensor noise, row k = sample k, width 2 (n, e)
STREAM_HEAD = 2  # heading sensor noise, row k = sample k, width 1
STREAM_BIAS = 3  # bias random-walk increments, row j = grid step j -> j+1, width 3
STREAM_WAVE_LIN = 4  # linear wave model (4) noise, row j = grid step j -> j+1, width 6
STREAM_HARMONICS = 5  # JONSWAP component frequencies and phases (drawn once)
# 6: the linear wave model's initial state (waves.py, LinearWaveModel)
STREAM_WIND = 7  # NPD gust component frequencies and phases (drawn once), wind.py


def generator(seed: int, stream: int, block: int = 0) -> np.random.Generator:
    """numpy Generator for (seed, stream, block)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(stream), int(block)]))


class KeyedNormal:
    """Row k (k >= 0) of standard-normal rows of fixed width, keyed by (seed, stream)."""

    def __init__(self, seed: int, stream: int, width: int):
        self.seed = int(seed)
        self.stream = int(stream)
        self.width = int(width)
        self._blk = -1
        self._rows: list = []

    def row(self, k: int) -> list:
        b = k // BLOCK
        if b != self._blk:
            self._rows = self.block(b).tolist()
            self._blk = b
        return self._rows[k - b * BLOCK]

    def block(self, b: int) -> np.ndarray:
        """Rows b BLOCK .. (b + 1) BLOCK - 1 as a (BLOCK, width) array (not cached)."""
        return generator(self.seed, self.stream, b).standard_normal((BLOCK, self.width))
