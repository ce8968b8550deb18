"""`trajectory_server replay RUN.mcap`: republish a recording onto its topics with the recorded
timing, like `ros2 bag play`, so that a controller under test can be fed from a recording."""

import time

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from .recording_reader import read_recording
from .recording_schema import message_class

MATCH_SETTLE = 0.3
"""Seconds to wait once a publisher sees its subscribers: the subscriber's side of the match
can lag, and a reliable volatile message sent before it completes is lost."""


def replay(node, path, rate=1.0, topics=None, loop=False, wait_for_subscribers=2.0, log=print):
    """Publish every recorded message (its CDR bytes, unchanged) on its topic at its log time,
    relative to the first, divided by `rate`. topics: topic names or suffixes to replay (None:
    all). Before the first message, wait up to `wait_for_subscribers` seconds for every topic
    to have a subscriber (DDS drops what is sent before they match). Returns the number of
    messages published."""
    recording = read_recording(path)
    if recording.truncated:
        log(f"{path}: the file is cut off (no footer): replaying up to its last complete chunk")
    wanted = [m for m in recording.messages
              if topics is None or any(m.topic == t or m.topic.endswith(t) for t in topics)]
    if not wanted:
        log("nothing to replay")
        return 0
    publishers = {}
    for topic in {m.topic for m in wanted}:
        latched = topic.endswith("/planned_trajectory")
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                         else DurabilityPolicy.VOLATILE)
        publishers[topic] = node.create_publisher(message_class(recording.topics[topic]), topic,
                                                  qos)
    deadline = time.monotonic() + wait_for_subscribers
    while time.monotonic() < deadline and not all(p.get_subscription_count()
                                                  for p in publishers.values()):
        time.sleep(0.02)
    time.sleep(MATCH_SETTLE)
    wanted.sort(key=lambda m: m.log_time)
    first = wanted[0].log_time
    published = 0
    while True:
        start = time.monotonic()
        for message in wanted:
            delay = start + (message.log_time - first) / 1e9 / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            publishers[message.topic].publish(message.data)
            published += 1
        if not loop:
            return published
