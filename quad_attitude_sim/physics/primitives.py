"""
The primitives that CPython and compiled code would round differently, one name each.

Everything else in the physics is written with ``+ - * /`` and ``math.sqrt``, which
round the same (IEEE 754) in CPython and in the compiled kernel. A function here has a
plain-Python body, used as it is by the interpreted path, and a compiled overload in
:mod:`.compiled` that returns the same bits for every input.
"""

import math

__all__ = ['hypot4']


def hypot4(x, y, z, w):
    """
    Return sqrt(x^2 + y^2 + z^2 + w^2), correctly rounded, without overflow or underflow.

    This is CPython's ``math.hypot`` of four values; the compiled overload reproduces it
    bit for bit (NaN and inf included: inf wins over NaN, as in CPython).
    """
    return math.hypot(x, y, z, w)
