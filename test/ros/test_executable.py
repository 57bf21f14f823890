"""The installed attitude_sim executable, found exactly as `ros2 run` finds it."""

import os
import signal

from harness import installed_config, NodeProcess, Probe, spin_until
import pytest
from rclpy.executors import SingleThreadedExecutor

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_installed_config_is_the_shipped_one():
    here = os.path.join(REPO, 'config', 'params.yaml')
    with open(installed_config()) as installed, open(here) as shipped:
        assert installed.read() == shipped.read()


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_executable_answers_a_torque_over_dds_and_exits_cleanly(context, namespace, signum):
    node = NodeProcess('--params-file', installed_config(), namespace=namespace)
    probe = Probe(context, namespace)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe.node)
    try:
        assert spin_until(executor, probe.connected, timeout_s=20), 'no output from the node'
        probe.send_torque(0.05, 0.0, 0.0)
        # 0.05 N m on J_x = 0.002 kg m^2: 25 rad/s^2, so omega_x grows by 0.3125 per step.
        assert spin_until(executor, lambda: probe.omega[-1].vector.x > 0.0, timeout_s=5)
        # Count steps after the torque took effect: zero steps that arrived meanwhile
        # (the torque's own trip over DDS) must not stand in for them.
        assert spin_until(executor, lambda: sum(m.vector.x > 0.0 for m in probe.omega) > 5,
                          timeout_s=5)
        xs = [m.vector.x for m in probe.omega if m.vector.x > 0.0]
        assert xs[1] - xs[0] == pytest.approx(0.3125, rel=1e-9)
        assert probe.omega[-1].header.frame_id == 'base_link'
    finally:
        code, output, _ = node.finish(signum)
        executor.shutdown()
        probe.node.destroy_node()
    assert code == 0, output
    assert 'Traceback' not in output


@pytest.mark.parametrize('argument, words', [
    ('step_size:=0.5', ["'step_size'", '<= 0.1']),
    ('step_size:=1', ["'step_size'", 'double']),
    ('inertia:=[0.001,0.001,0.004]', ["'inertia'", 'J_x + J_y >= J_z']),
    ('max_angular_velocity:=[0.0,30.0,30.0]', ["'max_angular_velocity'", '> 0']),
])
def test_invalid_start_up_parameter_exits_non_zero_with_one_clear_line(argument, words):
    code, output, seconds = NodeProcess('--params-file', installed_config(),
                                        '-p', argument).finish()
    assert code != 0
    assert 'Traceback' not in output
    [line] = [x for x in output.splitlines() if 'cannot start' in x]
    assert all(w in line for w in words), line
    assert seconds < 10


def test_malformed_params_file_exits_non_zero_with_one_clear_line(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('attitude_sim:\n  ros__parameters:\n    inertia: [0.002, 0.002\n')
    code, output, _ = NodeProcess('--params-file', str(bad)).finish()
    assert code != 0
    assert 'Traceback' not in output
    [line] = [x for x in output.splitlines() if 'cannot start' in x]
    assert 'params file' in line


def test_the_shipped_config_applies_in_a_namespace(context, namespace, tmp_path):
    # The shipped file keys its section /**/attitude_sim, so a namespaced node takes it; a
    # plain attitude_sim: key would match only /attitude_sim and leave this node on its
    # defaults without a word. One value is changed so that the file is seen to apply.
    with open(installed_config()) as shipped:
        text = shipped.read()
    assert 'max_torque: [0.1, 0.1, 0.1]' in text
    config = tmp_path / 'params.yaml'
    config.write_text(text.replace('max_torque: [0.1, 0.1, 0.1]', 'max_torque: [0.01, 0.1, 0.1]'))
    node = NodeProcess('--params-file', str(config), namespace=namespace)
    probe = Probe(context, namespace)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe.node)
    try:
        assert spin_until(executor, probe.connected, timeout_s=20), 'no output from the node'
        probe.send_torque(0.05, 0.0, 0.0)
        assert spin_until(executor, lambda: any(m.vector.x > 0.0 for m in probe.applied),
                          timeout_s=5)
        # Saturated to the file's 0.01 N m, not to the default 0.1.
        assert max(m.vector.x for m in probe.applied) == 0.01
    finally:
        code, output, _ = node.finish(signal.SIGINT)
        executor.shutdown()
        probe.node.destroy_node()
    assert code == 0, output


def test_the_installed_node_never_imports_numba_or_gymnasium(context, namespace, monkeypatch):
    # The interpreter lists every module it imports (-X importtime, through the environment
    # for the installed script) on stderr, which NodeProcess keeps with stdout.
    monkeypatch.setenv('PYTHONPROFILEIMPORTTIME', '1')
    node = NodeProcess('--params-file', installed_config(), namespace=namespace)
    monkeypatch.delenv('PYTHONPROFILEIMPORTTIME')
    probe = Probe(context, namespace)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe.node)
    try:
        assert spin_until(executor, probe.connected, timeout_s=20), 'no output from the node'
        probe.send_torque(0.05, 0.0, 0.0)
        assert spin_until(executor, lambda: sum(m.vector.x > 0.0 for m in probe.omega) > 5,
                          timeout_s=5)
    finally:
        code, output, _ = node.finish(signal.SIGINT)
        executor.shutdown()
        probe.node.destroy_node()
    assert code == 0, output
    imported = [line.split('|')[-1].strip() for line in output.splitlines()
                if line.startswith('import time:')]
    # The listing holds what the node's modules import (the entry point's own module is
    # loaded by importlib.import_module, which the listing leaves out).
    assert 'quad_attitude_sim.sim.simulator' in imported and 'numpy' in imported
    watched = ('numba', 'llvmlite', 'gymnasium', 'quad_attitude_sim')
    loaded = sorted(m for m in imported if m.split('.')[0] in watched)
    assert not [m for m in loaded if m.split('.')[0] != 'quad_attitude_sim'], loaded
    assert 'quad_attitude_sim.physics.compiled' not in loaded
    assert not any(m.startswith('quad_attitude_sim.envs') for m in loaded)
