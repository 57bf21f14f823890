"""
Seeded streams of standard normals for N bodies at once, free of ROS.

Stream i is exactly ``numpy.random.default_rng(seed_i).standard_normal``'s sequence, read
``width`` values at a time: numpy's Generator fills any shape in order from one stream,
so the values do not depend on how many are drawn per call. That is what makes a batch
of N noisy bodies (the Gymnasium vector env, a fleet) give bit for bit the numbers of N
single bodies with those seeds (:class:`.sensors.Gyro`, the ``turbulence`` profile of
:mod:`.profiles`), while each step costs a few numpy calls for all bodies: the draws
come from per-body blocks of ``block`` rows, refilled one body at a time when used up.
"""

import numpy as np

__all__ = ['NormalStreams']


class NormalStreams:
    """N independent seeded streams of standard normals, ``width`` per draw."""

    def __init__(self, n, width, block=64):
        self.n, self.width, self.block = int(n), int(width), int(block)
        self._generators = [None] * self.n
        self._buffer = np.empty((self.n, self.block, self.width))
        # Rows used in each body's block; block means used up (refill at the next draw).
        self._cursor = np.full(self.n, self.block, dtype=np.int64)

    def seed(self, index, seeds):
        """Restart the streams of bodies index (integers) from seeds (integers >= 0)."""
        index = np.atleast_1d(np.asarray(index, dtype=np.int64))
        seeds = np.broadcast_to(np.asarray(seeds, dtype=object), index.shape)
        for i, seed in zip(index.tolist(), seeds.tolist()):
            self._generators[i] = np.random.default_rng(int(seed))
        self._cursor[index] = self.block

    def draw(self, index):
        """Return the next ``width`` normals of each body in index: (len(index), width)."""
        cursor = self._cursor[index]
        spent = index[cursor >= self.block]
        for i in spent.tolist():
            self._buffer[i] = self._generators[i].standard_normal((self.block, self.width))
        if spent.size:
            self._cursor[spent] = 0
            cursor = self._cursor[index]
        self._cursor[index] = cursor + 1
        return self._buffer[index, cursor]
