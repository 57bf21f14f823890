"""The one QoS of every topic of this package's nodes, subscriptions and publishers alike."""

from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['QOS']

# One QoS for every topic, subscriptions and publishers alike.
QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                 depth=10)
