"""Fixtures of the tests that run real rclpy nodes over DDS: contexts, namespaces, rigs."""

import os

import pytest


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
