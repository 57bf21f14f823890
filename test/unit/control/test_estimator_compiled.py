"""
The estimator's filter step compiles for a batch and gives the interpreted bits.

filter_step is written under the rules of the package's compiled physics (only ``+ - *
/``, ``math.sqrt``, ``math.atan2`` and the quaternion functions the kernels compile):
compiled by numba as the kernels compile the plant step, body i of a batch of filters
is bit for bit the interpreted filter of that body.
"""

import numba
import numpy as np

from quad_attitude_sim.control import estimator
from quad_attitude_sim.physics import compiled, quaternion

compiled.jitable(estimator.filter_step, estimator._wrap)


@numba.njit(error_model='numpy')
def _filter_rows(q, bias, gyro, accel, mag, dt, gain, bias_gain, heading):
    """One filter step of N bodies in place: q (4, N), bias (3, N), the samples (3, N)."""
    for i in range(q.shape[1]):
        new_q, new_bias, _ = estimator.filter_step(
            (q[0, i], q[1, i], q[2, i], q[3, i]), (bias[0, i], bias[1, i], bias[2, i]),
            (gyro[0, i], gyro[1, i], gyro[2, i]), (accel[0, i], accel[1, i], accel[2, i]),
            (mag[0, i], mag[1, i], mag[2, i]), dt, (gain, bias_gain), heading)
        q[0, i], q[1, i], q[2, i], q[3, i] = new_q
        bias[0, i], bias[1, i], bias[2, i] = new_bias


def test_a_compiled_batch_of_filters_gives_the_interpreted_bits():
    rng = np.random.default_rng(3)
    n = 64
    q = rng.normal(size=(4, n))
    q /= np.linalg.norm(q, axis=0)
    bias = np.zeros((3, n))
    ours_q = [tuple(q[:, i]) for i in range(n)]
    ours_b = [(0.0, 0.0, 0.0)] * n
    heading = 0.5 * np.pi - 0.06
    for _ in range(200):
        gyro = rng.normal(scale=0.5, size=(3, n))
        accel = rng.normal(size=(3, n)) + np.array([[0.0], [0.0], [9.8]])
        mag = rng.normal(scale=1e-6, size=(3, n)) + np.array([[1e-6], [2e-5], [-4e-5]])
        _filter_rows(q, bias, gyro, accel, mag, 0.0125, 2.0, 0.02, heading)
        for i in range(n):
            ours_q[i], ours_b[i], _ = estimator.filter_step(
                ours_q[i], ours_b[i], tuple(gyro[:, i]), tuple(accel[:, i]),
                tuple(mag[:, i]), 0.0125, (2.0, 0.02), heading)
    assert all(tuple(q[:, i]) == ours_q[i] and tuple(bias[:, i]) == ours_b[i]
               for i in range(n))
    assert quaternion.IDENTITY not in ours_q
