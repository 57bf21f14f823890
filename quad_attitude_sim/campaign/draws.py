"""
A campaign configuration's bounded distributions and the checks of its values.

:class:`Distribution` (fixed, uniform, loguniform or choice, with a probability of exactly
0.0), :func:`distribution` (a value of the configuration: a number or a mapping), and the
checks the sections share: a mapping's keys, a 3-vector of values, a distribution's support
against a rule. Every refusal is a :class:`~..sim.params.ParameterError` naming the key.
"""

from dataclasses import dataclass
import math
from numbers import Integral, Real

from ..sim.params import ParameterError

KINDS = ('uniform', 'loguniform', 'choice')
AXES = ('x', 'y', 'z')


@dataclass(frozen=True)
class Distribution:
    """A bounded distribution of one value: kind, its arguments, and P(exactly 0.0)."""

    kind: str          # 'fixed', 'uniform', 'loguniform' or 'choice'
    values: tuple      # (value,), (lo, hi) or the choices
    zero: float = 0.0  # probability of 0.0 instead of a draw

    @property
    def low(self):
        """Return the smallest value it can draw."""
        low = min(self.values)
        return min(low, 0.0) if self.zero > 0.0 else low

    @property
    def high(self):
        """Return the largest value it can draw."""
        high = max(self.values)
        return max(high, 0.0) if self.zero > 0.0 else high

    def support(self):
        """Return the values or intervals it can draw: a list of (lo, hi), points as (v, v)."""
        if self.kind in ('uniform', 'loguniform'):
            parts = [(self.values[0], self.values[1])]
        else:
            parts = [(v, v) for v in self.values]
        if self.zero > 0.0:
            parts.append((0.0, 0.0))
        return parts

    @property
    def varies(self):
        """Return True when two draws can differ."""
        return self.low != self.high


def _number(key, value):
    if not isinstance(value, Real) or isinstance(value, bool) or not math.isfinite(value):
        raise ParameterError(key, value, 'must be a finite number')
    return float(value)


def _mapping(key, value, known):
    if not isinstance(value, dict):
        raise ParameterError(key, value, f'must be a mapping with keys {", ".join(known)}')
    for name in value:
        if name not in known:
            raise ParameterError(f'{key}.{name}' if key else str(name), value[name],
                                 f'unknown key; known: {", ".join(known)}')
    return value


def distribution(key, value):
    """Return the Distribution of a value: a number or a mapping (see the module docstring)."""
    if not isinstance(value, dict):
        return Distribution('fixed', (_number(key, value),))
    kinds = [k for k in value if k in KINDS]
    _mapping(key, value, KINDS + ('zero',))
    if len(kinds) != 1:
        raise ParameterError(key, value, f'must have exactly one of {", ".join(KINDS)}')
    kind = kinds[0]
    args = value[kind]
    if not isinstance(args, (list, tuple)) or not args:
        raise ParameterError(f'{key}.{kind}', args, 'must be a list of numbers')
    numbers = tuple(_number(f'{key}.{kind}', v) for v in args)
    if kind in ('uniform', 'loguniform'):
        if len(numbers) != 2 or not numbers[0] <= numbers[1]:
            raise ParameterError(f'{key}.{kind}', list(args), 'must be [low, high], low <= high')
        if kind == 'loguniform' and not numbers[0] > 0.0:
            raise ParameterError(f'{key}.{kind}', list(args), 'must have low > 0')
    zero = value.get('zero', 0.0)
    zero = _number(f'{key}.zero', zero)
    if not 0.0 <= zero <= 1.0:
        raise ParameterError(f'{key}.zero', zero, 'must be a probability in [0, 1]')
    return Distribution(kind, numbers, zero)


def _check_support(key, dist, rule, check):
    """Refuse dist unless every value it can draw passes check (on its intervals' ends)."""
    for lo, hi in dist.support():
        if not (check(lo) and check(hi)):
            raise ParameterError(key, _described(dist), f'can draw values outside {rule}')


def _described(dist):
    if dist.kind == 'fixed':
        return dist.values[0]
    out = {dist.kind: list(dist.values)}
    if dist.zero:
        out['zero'] = dist.zero
    return out


def _vector(key, value, names=AXES):
    if not isinstance(value, (list, tuple)) or len(value) != len(names):
        raise ParameterError(key, value, f'must be a list of {len(names)} values '
                             '(numbers or distributions)')
    return {f'{key}.{n}': distribution(f'{key}.{n}', v) for n, v in zip(names, value)}


def _integer(key, value, low):
    if not isinstance(value, Integral) or isinstance(value, bool) or value < low:
        raise ParameterError(key, value, f'must be an integer >= {low}')
    return int(value)


def _positive(v):
    return v > 0.0


def _non_negative(v):
    return v >= 0.0
