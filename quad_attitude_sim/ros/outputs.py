"""
The simulator nodes' outputs: made once per vehicle, filled and published from one state.

attitude_sim and each vehicle of fleet_sim have the same outputs (:func:`make_outputs`),
published lazily through :class:`~.endpoints.LazyOutputs` (:func:`publish_state`,
:func:`publish_raw`, :func:`publish_rotors`). A sensor of its own in
:data:`~..sim.sensors.SENSORS` (not the IMU's) that is on has its topic too
(:func:`sensor_outputs`, :func:`publish_sensors`): its module names the topic, the
message type and the frame, and fills the message from a reading.
"""

import importlib

from geometry_msgs.msg import PoseStamped, Vector3Stamped
from sensor_msgs.msg import Imu, JointState, MagneticField
from std_msgs.msg import Float64

from . import endpoints
from .qos import QOS
from ..sim.mixer import ROTOR_NAMES
from ..sim.sensors import SENSORS

__all__ = ['make_outputs', 'publish_raw', 'publish_rotors', 'publish_sensors', 'publish_state',
           'raw_active', 'sensor_outputs']


def make_outputs(node, prefix, header, world_header, imu_header, imu_events=None,
                 motors=False):
    """
    Return attitude_sim's outputs under prefix ('' or 'uav1/'): {name: (publisher, message)}.

    The body messages share header (frame and stamp), pose shares world_header, the raw
    IMU topics imu_header (the IMU's frame); imu_events: the PublisherEventCallbacks of
    the imu, imu/data_raw and imu/mag publishers, if any. Fill and publish them with
    :func:`publish_state` and :func:`publish_raw` (fleet_sim's vehicles have the same);
    with motors also ``rotor_speeds`` (:func:`publish_rotors`).
    """
    def stamped(msg_type, topic, **kwargs):
        msg = msg_type()
        msg.header = header
        return endpoints.create_publisher(node, msg_type, prefix + topic, QOS, **kwargs), msg

    outputs = {
        'angular_velocity': stamped(Vector3Stamped, 'angular_velocity'),
        'angular_acceleration': stamped(Vector3Stamped, 'angular_acceleration'),
        'applied_torque': stamped(Vector3Stamped, 'applied_torque'),
        'imu': stamped(Imu, 'imu', event_callbacks=imu_events),
        'kinetic_energy': (endpoints.create_publisher(node, Float64, prefix + 'kinetic_energy',
                                                      QOS), Float64()),
        'pose': stamped(PoseStamped, 'pose'),
        'imu_raw': stamped(Imu, 'imu/data_raw', event_callbacks=imu_events),
        'imu_mag': stamped(MagneticField, 'imu/mag', event_callbacks=imu_events),
    }
    outputs['pose'][1].header = world_header
    outputs['imu_raw'][1].header = outputs['imu_mag'][1].header = imu_header
    # REP 145: a raw IMU has no orientation estimate.
    outputs['imu_raw'][1].orientation_covariance[0] = -1.0
    # REP 145: element 0 = -1 marks a quantity with no estimate; the ground-truth
    # orientation carries zero covariance, the rate its gyro's white-noise variance
    # (zero while the gyro model is off).
    outputs['imu'][1].linear_acceleration_covariance[0] = -1.0
    if motors:
        outputs['rotor_speeds'] = stamped(JointState, 'rotor_speeds')
        outputs['rotor_speeds'][1].name = list(ROTOR_NAMES)
    return outputs


# The Vector3Stamped outputs of publish_state, in its argument order.
_VECTOR_OUTPUTS = ('angular_velocity', 'angular_acceleration', 'applied_torque')


def publish_state(out, angular_velocity, angular_acceleration, applied_torque, orientation,
                  gyro, kinetic_energy, imu=True):
    """
    Fill and publish the active outputs of :func:`make_outputs` (refreshed) with one state.

    Vectors are 3 floats (rad/s, rad/s^2, N m), orientation [x, y, z, w]; gyro is
    (measured, gyro_variance): the gyro's reading for imu (the truth while its model is
    off) and its variance in (rad/s)^2; angular_velocity is always the truth. Headers
    are stamped already. imu False (an imu dropout) leaves imu out.
    """
    measured, gyro_variance = gyro
    outputs = out.outputs
    for topic, vector in zip(_VECTOR_OUTPUTS,
                             (angular_velocity, angular_acceleration, applied_torque)):
        pub, msg = outputs[topic]
        if pub.active:
            v = msg.vector
            v.x, v.y, v.z = vector
            pub.send(msg)
    pub, message = outputs['imu']
    if pub.active and imu:
        o = message.orientation
        o.x, o.y, o.z, o.w = orientation
        w = message.angular_velocity
        w.x, w.y, w.z = measured
        covariance = message.angular_velocity_covariance
        if covariance[0] != gyro_variance:
            covariance[0] = covariance[4] = covariance[8] = gyro_variance
        pub.send(message)
    pub, energy = outputs['kinetic_energy']
    if pub.active:
        energy.data = kinetic_energy
        pub.send(energy)
    pub, pose = outputs['pose']
    if pub.active:
        o = pose.pose.orientation
        o.x, o.y, o.z, o.w = orientation
        pub.send(pose)


def raw_active(out):
    """Return True when imu/data_raw or imu/mag of out (refreshed) has a reader."""
    outputs = out.outputs
    return outputs['imu_raw'][0].active or outputs['imu_mag'][0].active


def _diagonal(covariance, variance):
    if covariance[0] != variance:
        covariance[0] = covariance[4] = covariance[8] = variance


def publish_raw(out, measured, gyro_variance, specific_force, accelerometer_variance,
                magnetic_field, magnetometer_variance):
    """
    Fill and publish imu/data_raw and imu/mag of out (refreshed) with one IMU sample.

    measured: the gyro's reading (rad/s) with its variance ((rad/s)^2); specific_force
    (m/s^2) and magnetic_field (T) with theirs, or None when not sampled (nothing then
    goes out: a reader that has just matched is served from the next step on).
    """
    if specific_force is None:
        return
    outputs = out.outputs
    # The field first: a reader that fuses the latest field with each raw sample finds
    # this step's.
    pub, mag = outputs['imu_mag']
    if pub.active:
        m = mag.magnetic_field
        m.x, m.y, m.z = magnetic_field
        _diagonal(mag.magnetic_field_covariance, magnetometer_variance)
        pub.send(mag)
    pub, raw = outputs['imu_raw']
    if pub.active:
        w = raw.angular_velocity
        w.x, w.y, w.z = measured
        a = raw.linear_acceleration
        a.x, a.y, a.z = specific_force
        _diagonal(raw.angular_velocity_covariance, gyro_variance)
        _diagonal(raw.linear_acceleration_covariance, accelerometer_variance)
        pub.send(raw)


def publish_rotors(out, speeds):
    """Publish the rotor speeds (4 floats, rad/s) on rotor_speeds if it is active."""
    pub, msg = out.outputs['rotor_speeds']
    if pub.active:
        msg.velocity = speeds
        pub.send(msg)


def _message_type(name):
    """Return the message class of a type name 'package/msg/Type'."""
    package, _, type_name = name.partition('/msg/')
    return getattr(importlib.import_module(package + '.msg'), type_name)


def sensor_outputs(node, prefix, params):
    """
    Return {sensor name: (publisher, message)} for each sensor of its own that is on.

    Its module gives TOPIC (under prefix), MESSAGE ('package/msg/Type', stamped), FRAME
    ('world': world_frame_id, 'body': frame_id) and fill(message, reading). Each
    message has a header of its own: it carries its sample's stamp.
    """
    outputs = {}
    for sensor in SENSORS:
        if getattr(sensor, 'IMU', False) or not sensor.on(params):
            continue
        msg_type = _message_type(sensor.MESSAGE)
        msg = msg_type()
        msg.header.frame_id = params.world_frame_id if sensor.FRAME == 'world' else params.frame_id
        outputs[sensor.NAME] = (endpoints.create_publisher(node, msg_type, prefix + sensor.TOPIC,
                                                           QOS), msg)
    return outputs


_BY_NAME = {sensor.NAME: sensor for sensor in SENSORS}
_NS = 1_000_000_000


def publish_sensors(out, names, readings, anchor_ns, sent):
    """
    Publish each new sample of the sensors names (of :func:`sensor_outputs`) in readings.

    A reading is published once, stamped with its sample's time (anchor_ns plus its
    simulated ns, the stamps of the other topics); sent: {name: simulated ns of the last
    sample published}, updated here (clear it when simulated time restarts).
    """
    outputs = out.outputs
    for name in names:
        reading = readings.get(name)
        if reading is None:
            continue
        sensor = _BY_NAME[name]
        stamp_ns = sensor.stamp_ns(reading)
        if sent.get(name) == stamp_ns:
            continue
        pub, msg = outputs[name]
        if not pub.active:
            continue
        sent[name] = stamp_ns
        stamp = msg.header.stamp
        stamp.sec, stamp.nanosec = divmod(anchor_ns + stamp_ns, _NS)
        sensor.fill(msg, reading)
        pub.send(msg)
