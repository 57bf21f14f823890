"""The attitude in standard viewers: pose, /tf, the RViz config and the PlotJuggler layout."""

import importlib.util
import os
import signal
import time
import xml.etree.ElementTree as ElementTree

from ament_index_python.packages import get_package_share_directory
from geometry_msgs.msg import PoseStamped
from harness import installed_config, NodeProcess, spin_until, stamp_ns, STEP_NS
import pytest
from quad_attitude_sim.ros.qos import QOS
from quad_attitude_sim.sim import params
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
import yaml

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# Gate, not stub: the /tf path runs where tf2_msgs really imports (a system ROS 2).
HAVE_TF2_MSGS = importlib.util.find_spec('tf2_msgs') is not None
SHARE = get_package_share_directory('quad_attitude_sim')


# Deep subscription queues: the in-process rig catches up in bursts of steps under load.
DEEP = QoSProfile(reliability=QOS.reliability, history=QOS.history, depth=1000)
PROBE = {'depth': DEEP.depth}


def subscribe(r, kind, topic):
    received = []
    r.probe.node.create_subscription(kind, topic, received.append, DEEP)
    return received


def set_parameter(r, name, value):
    return r.sim.set_parameters([Parameter(name, value=value)])[0]


def test_pose_is_the_imu_orientation_in_the_world_frame_at_every_step(rig):
    r = rig(probe_kwargs=PROBE, initial_angular_velocity=[1.0, -2.0, 0.5])
    poses = subscribe(r, PoseStamped, 'pose')
    assert spin_until(r.executor, lambda: len(poses) >= 30)
    imu = {stamp_ns(m): m for m in r.probe.imu}
    matched = [p for p in poses if stamp_ns(p) in imu]
    assert len(matched) >= len(poses) - 2     # the last imu may still be on its way
    for p in matched:
        assert p.pose.orientation == imu[stamp_ns(p)].orientation
        assert (p.pose.position.x, p.pose.position.y, p.pose.position.z) == (0.0, 0.0, 0.0)
    assert {p.header.frame_id for p in poses} == {'world'}
    # The body turns: the attitude on pose changes from step to step.
    assert poses[0].pose.orientation != poses[-1].pose.orientation
    stamps = [stamp_ns(p) for p in poses]
    assert all(b - a == STEP_NS for a, b in zip(stamps, stamps[1:]))


def test_pose_and_tf_are_lazy_outputs_filled_only_while_subscribed(rig):
    r = rig(initial_angular_velocity=[1.0, -2.0, 0.5])
    outputs = r.sim._outputs
    lazy = ['pose'] + (['tf'] if HAVE_TF2_MSGS else [])
    assert all(name in outputs for name in lazy)
    steps = r.sim.simulator.step_count
    assert spin_until(r.executor, lambda: r.sim.simulator.step_count >= steps + 20)
    # The body turned, but nobody subscribed: the reusable messages were never filled.
    assert tuple(r.sim.simulator.orientation) != (0.0, 0.0, 0.0, 1.0)
    untouched = [outputs['pose'][1].pose.orientation] + (
        [outputs['tf'][1].transforms[0].transform.rotation] if HAVE_TF2_MSGS else [])
    assert all((q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0) for q in untouched)
    assert not set(lazy) & set(outputs.published())
    poses = subscribe(r, PoseStamped, 'pose')
    assert spin_until(r.executor, lambda: len(poses) >= 3)
    assert 'pose' in outputs.published()
    q = poses[-1].pose.orientation
    assert (q.x, q.y, q.z, q.w) != (0.0, 0.0, 0.0, 1.0)


def test_world_frame_id_changes_at_runtime_and_never_equals_frame_id(rig):
    r = rig()
    poses = subscribe(r, PoseStamped, 'pose')
    assert spin_until(r.executor, lambda: len(poses) >= 3)
    assert set_parameter(r, 'world_frame_id', 'map').successful
    n = len(poses)
    assert spin_until(r.executor, lambda: len(poses) >= n + 5)
    assert poses[-1].header.frame_id == 'map'
    assert r.probe.imu[-1].header.frame_id == 'base_link'
    for name, value in (('world_frame_id', 'base_link'), ('frame_id', 'map')):
        result = set_parameter(r, name, value)
        assert not result.successful
        assert "'world_frame_id'" in result.reason and 'must differ from frame_id' in result.reason
    assert (r.sim._params.frame_id, r.sim._params.world_frame_id) == ('base_link', 'map')


@pytest.mark.skipif(HAVE_TF2_MSGS, reason='tf2_msgs imports here: the /tf test runs instead')
def test_without_tf2_msgs_the_node_says_once_why_tf_is_off_and_publishes_none(rig, namespace):
    r = rig()
    published = dict(r.sim.get_publisher_names_and_types_by_node('attitude_sim', namespace))
    assert '/tf' not in published and f'{namespace}/pose' in published
    node = NodeProcess('--params-file', installed_config(), namespace=namespace + '/exe')
    deadline = time.monotonic() + 20
    while 't = 1.000 s' not in node.output() and time.monotonic() < deadline:
        time.sleep(0.05)
    code, output, _ = node.finish(signal.SIGINT)
    assert code == 0, output
    [line] = [x for x in output.splitlines() if '/tf' in x]
    assert '/tf off' in line and 'tf2_msgs' in line and 'pose' in line


@pytest.mark.skipif(not HAVE_TF2_MSGS,
                    reason='tf2_msgs does not import (wheels-only set-up): /tf is off there')
def test_tf_carries_world_to_body_at_most_at_tf_rate(rig):
    from tf2_msgs.msg import TFMessage
    r = rig(probe_kwargs=PROBE, initial_angular_velocity=[1.0, -2.0, 0.5])
    tfs = subscribe(r, TFMessage, '/tf')
    poses = subscribe(r, PoseStamped, 'pose')
    assert spin_until(r.executor, lambda: len(tfs) >= 20)
    stamps = [stamp_ns(t.transforms[0]) for t in tfs]
    # 50 Hz is one transform per 20 ms of simulated time at most: every second 12.5 ms step.
    assert all(b - a == 2 * STEP_NS for a, b in zip(stamps, stamps[1:]))
    pose = {stamp_ns(p): p for p in poses}
    for t in tfs:
        [transform] = t.transforms
        assert (transform.header.frame_id, transform.child_frame_id) == ('world', 'base_link')
        v = transform.transform.translation
        assert (v.x, v.y, v.z) == (0.0, 0.0, 0.0)
        if stamp_ns(transform) in pose:
            assert transform.transform.rotation == pose[stamp_ns(transform)].pose.orientation
    # tf_rate at the step rate: every step; 0.0: none.
    assert set_parameter(r, 'tf_rate', 80.0).successful
    spin_until(r.executor, lambda: False, timeout_s=0.3)   # transforms still on their way
    n = len(tfs)
    assert spin_until(r.executor, lambda: len(tfs) >= n + 10)
    later = [stamp_ns(t.transforms[0]) for t in tfs[n:]]
    assert all(b - a == STEP_NS for a, b in zip(later, later[1:]))
    assert set_parameter(r, 'tf_rate', 0.0).successful
    spin_until(r.executor, lambda: False, timeout_s=0.3)
    n = len(tfs)
    steps = len(r.probe.omega)
    assert spin_until(r.executor, lambda: len(r.probe.omega) >= steps + 20)
    assert len(tfs) == n


def rviz_displays():
    with open(os.path.join(SHARE, 'config', 'attitude_sim.rviz')) as f:
        config = yaml.safe_load(f)
    return config['Visualization Manager']


def test_rviz_config_is_installed_and_shows_what_attitude_sim_publishes(rig, namespace):
    shipped = os.path.join(REPO, 'config',
                           'attitude_sim.rviz')
    with open(shipped) as a, open(os.path.join(SHARE, 'config', 'attitude_sim.rviz')) as b:
        assert a.read() == b.read()
    manager = rviz_displays()
    assert manager['Global Options']['Fixed Frame'] == params.defaults().world_frame_id
    displays = {d['Class']: d for d in manager['Displays']}
    assert {'rviz_default_plugins/Pose', 'rviz_default_plugins/TF',
            'rviz_imu_plugin/Imu'} <= displays.keys()
    expected = {'rviz_default_plugins/Pose': 'geometry_msgs/msg/PoseStamped',
                'rviz_imu_plugin/Imu': 'sensor_msgs/msg/Imu'}
    r = rig()
    published = dict(r.sim.get_publisher_names_and_types_by_node('attitude_sim', namespace))
    for cls, kind in expected.items():
        topic = displays[cls]['Topic']
        # Absolute in the config; the test's node lives in a namespace of its own.
        assert published[namespace + topic['Value']] == [kind]
        # A reliable, volatile subscription matches the node's QoS.
        assert (topic['Reliability Policy'], topic['Durability Policy']) == ('Reliable',
                                                                             'Volatile')


def test_plotjuggler_layout_names_fields_that_attitude_sim_publishes(rig, namespace):
    tree = ElementTree.parse(os.path.join(SHARE, 'config', 'attitude_sim.plotjuggler.xml'))
    curves = [c.get('name') for c in tree.iter('curve')]
    assert {'/angular_velocity/vector/x', '/angular_velocity/vector/y',
            '/angular_velocity/vector/z'} <= set(curves)
    r = rig()
    published = dict(r.sim.get_publisher_names_and_types_by_node('attitude_sim', namespace))
    for curve in curves:
        _, topic, *path = curve.split('/')
        [kind] = published[f'{namespace}/{topic}']
        package, _, name = kind.split('/')
        value = getattr(importlib.import_module(f'{package}.msg'), name)()
        for field in path:
            value = getattr(value, field)
        assert isinstance(value, float), curve
