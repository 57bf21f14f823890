"""
Reference computations the unit tests check the package against, written from their sources.

Importable from every test under test/unit (test/unit/conftest.py puts this folder on the
path), so that a test module never imports another test module.
"""

import math

import numpy as np


def allan_deviation(y, m):
    """Return the overlapping Allan deviation of samples y at m samples per cluster (IEEE 952)."""
    c = np.concatenate([[0.0], np.cumsum(y)])
    means = (c[m:] - c[:-m]) / m            # every cluster mean, overlapping
    d = means[m:] - means[:-m]              # successive clusters, m samples apart
    return math.sqrt(0.5 * np.mean(d * d))
