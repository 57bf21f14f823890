"""
Shared test set-up: a ROS domain of this run's own, private contexts, probes.

The domain is claimed with a lock file before any test touches rclpy, so two
test runs on one machine never share a domain, and discovery is limited to
localhost, so nothing from the network reaches the tests. Subprocesses that
the tests start inherit both settings through the environment.
"""

import os

import pytest
from quad_attitude_sim.tools.ros_domain import claim_domain

_DOMAIN, _DOMAIN_LOCK = claim_domain()   # held open for the whole run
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
