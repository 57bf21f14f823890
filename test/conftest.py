"""
Shared test set-up: a ROS domain of this run's own, private contexts, probes.

The domain is claimed with a lock file before any test touches rclpy, so two
test runs on one machine never share a domain, and discovery is limited to
localhost, so nothing from the network reaches the tests. Subprocesses that
the tests start inherit both settings through the environment.
"""

import os

import pytest
from quad_attitude_sim.ros.domain import claim_domain

_DOMAIN, _DOMAIN_LOCK = claim_domain()   # held open for the whole run
os.environ['ROS_DOMAIN_ID'] = str(_DOMAIN)
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


@pytest.fixture
def ros_domain():
    """Return the ROS_DOMAIN_ID this test run owns."""
    return _DOMAIN
