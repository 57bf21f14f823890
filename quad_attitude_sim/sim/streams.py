"""
Seeded streams of standard normals for N bodies at once, free of ROS.

Stream i is exactly ``numpy.random.default_rng(seed_i).standard_normal``'s sequence, read
``width`` values at a time: numpy's Generator fills any shape in order from one stream,
so the values do not depend on how many are drawn per call. That is what makes a batch
of N noisy bodies (the Gymnasium vector env, a fleet) give bit for bit the numbers of N
single bodies with those seeds (:class:`.sensors.Gyro`, the ``turbulence`` profile of
:mod:`.profiles`), while each step costs a few numpy calls for all bodies: the draws
come from per-body blocks of ``block`` draws, refilled one body at a time when used up
(one Generator call per body and block), and the bodies that are in step with each
other (all of them, unless some were re-seeded) are read as one slice.
"""

import numpy as np

__all__ = ['NormalStreams', 'generator']

# The blocks of all bodies together take at most about this many bytes.
_BUFFER_BYTES = 1 << 24


def generator(seed, key=()):
    """
    Return the numpy Generator of seed (an integer >= 0) and spawn key (integers).

    The empty key is ``numpy.random.default_rng(seed)`` itself; any other key is
    ``default_rng(SeedSequence(seed, spawn_key=key))``, a stream of its own that no other
    seed or key gives (numpy pads the seed's words before the key's, so no seed below
    2^128 meets a keyed stream).
    """
    if not key:
        return np.random.default_rng(int(seed))
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=tuple(key)))


class NormalStreams:
    """
    N independent seeded streams of standard normals, ``width`` per draw.

    key: the spawn key of every stream (:func:`generator`); body i seeded with s draws from
    ``generator(s, key)``.
    """

    def __init__(self, n, width, block=None, key=()):
        self.n, self.width = int(n), int(width)
        self.key = tuple(key)
        if block is None:
            block = min(64, max(8, _BUFFER_BYTES // (8 * self.width * max(self.n, 1))))
        self.block = int(block)
        self._generators = [None] * self.n
        # Draw k of body i is _buffer[i, k]: each body's block is contiguous, so that a
        # refill writes it in place, and a draw of bodies in step is one strided slice.
        self._buffer = np.empty((self.n, self.block, self.width))
        # Draws used in each body's block; block means used up (refill at the next draw).
        self._cursor = np.full(self.n, self.block, dtype=np.int64)
        self._everyone = np.arange(self.n)

    def seed(self, index, seeds):
        """
        Restart the streams of bodies index (integers, no repeats) from seeds (integers >= 0).

        A restarted body joins the other bodies' step after their next draw (the
        order of a vector env's auto-reset: reset now, the others step, then all
        step together): its first draws fill its block from there, so that the draws
        of all bodies stay one slice. Any other order gives the same numbers.
        """
        index = np.atleast_1d(np.asarray(index, dtype=np.int64))
        seeds = np.broadcast_to(np.asarray(seeds, dtype=object), index.shape)
        others = np.ones(self.n, dtype=bool)
        others[index] = False
        rest = self._cursor[others]
        start = self.block
        if rest.size and np.all(rest == rest[0]):
            start = min(int(rest[0]) + 1, self.block)
        for i, seed in zip(index.tolist(), seeds.tolist()):
            stream = generator(seed, self.key)
            self._generators[i] = stream
            if start < self.block:
                stream.standard_normal(out=self._buffer[i, start:])
        self._cursor[index] = start

    def select(self, index):
        """Return index as an integer array, or slice(None) when it is every body in order."""
        index = np.asarray(index, dtype=np.int64)
        if index.size == self.n and np.array_equal(index, self._everyone):
            return slice(None)
        return index

    def draw(self, index):
        """Return the next ``width`` normals of each body in index (no repeats): (k, width)."""
        index = np.asarray(index, dtype=np.int64)
        cursor = self._cursor[index]
        spent = index[cursor >= self.block]
        for i in spent.tolist():
            self._generators[i].standard_normal(out=self._buffer[i])
        if spent.size:
            self._cursor[spent] = 0
            cursor = self._cursor[index]
        self._cursor[index] = cursor + 1
        if cursor.size and np.all(cursor == cursor[0]):
            if isinstance(self.select(index), slice):
                return self._buffer[:, cursor[0]].copy()
            return self._buffer[index, cursor[0]]
        return self._buffer[index, cursor]
