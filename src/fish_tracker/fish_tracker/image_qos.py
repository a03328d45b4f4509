"""QoS of image_raw: one definition for the project's camera publishers and tracker_node.

Reliable by default on both sides, so no frame is lost in transport (over loopback, best effort
loses some 640 x 480 frames with the default socket buffers). The subscriber keeps only the newest
frame (KEEP_LAST, depth 1): a tracker that falls behind processes the newest frame rather than a
backlog that only adds latency. The publishers keep a few frames for retransmission. A camera
driver that publishes best effort needs the subscriber to be best effort too
(tracker_node's image_reliability: best_effort).
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .sources import RELIABILITIES

SUBSCRIBER_DEPTH = 1
PUBLISHER_DEPTH = 5


def image_qos(reliability='reliable', depth=SUBSCRIBER_DEPTH):
    """QoSProfile for image_raw: 'reliable' or 'best_effort', volatile, KEEP_LAST depth."""
    if reliability not in RELIABILITIES:
        raise ValueError(f"image reliability must be 'reliable' or 'best_effort', got {reliability!r}")
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, durability=DurabilityPolicy.VOLATILE,
                      reliability=ReliabilityPolicy.RELIABLE if reliability == 'reliable'
                      else ReliabilityPolicy.BEST_EFFORT)
