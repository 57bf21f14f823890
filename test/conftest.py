"""
Shared test set-up: a ROS domain of this run's own, private contexts, probes.

The domain is claimed with a lock file before any test touches rclpy, so two
test runs on one machine never share a domain, and discovery is limited to
localhost, so nothing from the network reaches the tests. Subprocesses that
the tests start inherit both settings through the environment.
"""

import fcntl
import os
import random

import pytest

DOMAIN_LOCK_DIR = '/tmp'


def _claim_domain():
    first = random.Random(os.getpid()).randrange(1, 101)
    for offset in range(100):
        domain = 1 + (first + offset - 1) % 100   # 1..100; 0 is what users run on
        handle = open(os.path.join(DOMAIN_LOCK_DIR, f'quad_attitude_sim_domain_{domain}.lock'),
                      'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError('no free ROS_DOMAIN_ID in 1..100 for the tests')


_DOMAIN, _DOMAIN_LOCK = _claim_domain()   # held open for the whole run
os.environ['ROS_DOMAIN_ID'] = str(_DOMAIN)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


@pytest.fixture
def ros_domain():
    """Return the ROS_DOMAIN_ID this test run owns."""
    return _DOMAIN


@pytest.fixture
def context():
    """Give a private rclpy Context, initialised for one test and shut down after it."""
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.fixture
def namespace(request):
    """Return a namespace of the test's own, so no two tests' topics can meet."""
    name = ''.join(c if c.isalnum() else '_' for c in request.node.name)
    return f'/t{os.getpid()}_{name}'[:200]


@pytest.fixture
def rig(context, namespace):
    """Make attitude_sim + probe rigs (harness.Rig) in this test's namespace; close them after."""
    from harness import Rig
    made = []

    def make(suffix='', probe_kwargs=None, **overrides):
        made.append(Rig(context, namespace + suffix, probe_kwargs, **overrides))
        return made[-1]
    yield make
    for r in made:
        r.close()
