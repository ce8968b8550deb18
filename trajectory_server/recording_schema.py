"""What a recording says about its messages, as rosbag2's MCAP storage writes it: each
message type's schema (``pkg/msg/Type``, encoding ``ros2msg``: the full .msg text with its
dependencies), each channel's ``offered_qos_profiles`` (YAML, every key as rosbag2 Jazzy writes
it), the node's parameters as the ``trajectory_server`` metadata record (name -> YAML text) and
the recorder's closing record; the names of message types and their classes. Shared by the
writer (recording_writer) and the reader (recording_reader).
"""

import importlib
import math
import pathlib
import re
import sys

import yaml

METADATA_NAME = "trajectory_server"
"""Name of the MCAP metadata record that holds the parameters."""
CLOSING_METADATA = "trajectory_server_recording"
"""Name of the metadata record the writer adds last: `messages` (in the file), `dropped` (by
the recorder, its queue full; "unknown" if it was not closed), `closed` ("true", or "false"
when the caller ended without closing, e.g. kill -9)."""
DEFINITION_SEPARATOR = "=" * 80
PRIMITIVE_TYPES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
                   "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring"}
_DURATION_INFINITE = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE


class RecordingError(ValueError):
    """A file that cannot be read as a recording, or a message type that cannot be recorded."""


# --- message definitions -----------------------------------------------------------------------

def type_name(msg_type):
    """The ROS type name of a generated message class: 'sensor_msgs/msg/JointState'."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def _msg_file(package, name):
    """The .msg file of package/name: from the ament index when it knows the package, else
    under sys.prefix/share (the pip wheels)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        share = pathlib.Path(get_package_share_directory(package))
    except (ImportError, LookupError, OSError, ValueError):  # not installed, not indexed
        share = pathlib.Path(sys.prefix) / "share" / package
    path = share / "msg" / f"{name}.msg"
    if not path.is_file():
        path = pathlib.Path(sys.prefix) / "share" / package / "msg" / f"{name}.msg"
    if not path.is_file():
        raise RecordingError(f"no message definition for {package}/msg/{name} (looked for "
                             f"{path})")
    return path.read_text()


def _dependencies(text, package):
    """The non-primitive field types of a .msg text as sorted 'pkg/Type' names (nested arrays,
    bounded sequences and bounded strings included; constants are primitive)."""
    found = set()
    for line in text.splitlines():
        words = line.split("#", 1)[0].split()
        if len(words) < 2:
            continue
        base = re.match(r"[A-Za-z0-9_/]*", words[0]).group()
        if not base or base in PRIMITIVE_TYPES:
            continue
        parts = base.split("/")
        found.add(f"{package}/{base}" if len(parts) == 1 else f"{parts[0]}/{parts[-1]}")
    return sorted(found)


def message_definition(msg_type):
    """The full ros2msg text of a message class, as rosbag2 stores it: the type's .msg text,
    then each dependency (depth first, each once) after a line of 80 '=' and 'MSG: pkg/Type'."""
    package, _, name = type_name(msg_type).split("/")
    seen = set()

    def expand(package, name):
        text = _msg_file(package, name)
        for dependency in _dependencies(text, package):
            if dependency not in seen:
                seen.add(dependency)
                text += f"\n{DEFINITION_SEPARATOR}\nMSG: {dependency}\n"
                text += expand(*dependency.split("/"))
        return text

    return expand(package, name)


def message_class(name):
    """The generated class for 'pkg/msg/Type', or None if it is not installed."""
    parts = name.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        return None
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError):
        return None


# --- QoS and parameters ------------------------------------------------------------------------

def _duration(value):
    """A QoS duration as rosbag2 writes it; rmw's default (0) is reported as infinite."""
    ns = value.nanoseconds
    return dict(_DURATION_INFINITE) if ns == 0 else {"sec": ns // 10**9, "nsec": ns % 10**9}


def qos_yaml(qos):
    """`offered_qos_profiles` for one rclpy QoSProfile: a YAML list with one complete entry,
    policies by name, as rosbag2 (Jazzy, metadata version 9) writes them."""
    entry = {"history": qos.history.name.lower(), "depth": int(qos.depth),
             "reliability": qos.reliability.name.lower(),
             "durability": qos.durability.name.lower(),
             "deadline": _duration(qos.deadline), "lifespan": _duration(qos.lifespan),
             "liveliness": qos.liveliness.name.lower(),
             "liveliness_lease_duration": _duration(qos.liveliness_lease_duration),
             "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions)}
    return yaml.safe_dump([entry], sort_keys=False, default_flow_style=False)


def parameter_yaml(value):
    """A parameter value as one line of YAML: [2.175, 2.175], 100.0, quintic, true, null."""
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        value = value.tolist()
    if isinstance(value, tuple):
        value = list(value)
    text = yaml.safe_dump(value, default_flow_style=True, width=math.inf)
    return text.removesuffix("\n...\n").strip()
