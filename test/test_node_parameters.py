"""Parameters of the running node over real DDS (node in its own process): every parameter
abused at run time, the robot's limits as a ceiling, blend_acceleration as one value, and the
dump -> --params-file -> same node round trip. Bad start-up values: test_node_startup.py."""

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import Harness, start_server, stop_server

from trajectory_server.parameters import TABLE
from trajectory_server.robot import load_robot

ROOT = Path(__file__).resolve().parent.parent
PANDA = load_robot("panda")
J = len(PANDA.joint_names)
J1, J3 = "panda_joint1", "panda_joint3"
NAN, INF = math.nan, math.inf
READ_ONLY = sorted(name for name, spec in TABLE.items() if spec.read_only)

# How each writable parameter is abused, by its kind (the README's types).
NUMBER = {"wrong type": "abc", "list": [1.0, 2.0], "bool": True, "nan": NAN, "inf": INF,
          "-inf": -INF, "negative": -1.0, "zero": 0.0, "huge": 1e308, "tiny": 1e-300,
          "deletion": None}
INTEGER = {"wrong type": "abc", "double": 2.5, "list": [1, 2], "bool": True, "nan": NAN,
           "inf": INF, "negative": -1, "zero": 0, "huge": 2**62, "tiny": 1e-300,
           "deletion": None}
PER_JOINT = {"wrong type": "abc", "strings": ["a"] * J, "one number": 1.0, "nan": [NAN] * J,
             "inf": [INF] * J, "negative": [-1.0] * J, "zero": [0.0] * J, "huge": [1e308] * J,
             "tiny": [1e-300] * J, "short": [1.0] * (J - 1), "long": [1.0] * (J + 1),
             "empty": [], "deletion": None}
BLEND = {"wrong type": "abc", "strings": ["a"], "nan": NAN, "nan list": [NAN] * J, "inf": INF,
         "negative": -1.0, "negative list": [-1.0] * J, "zero": 0.0, "zero list": [0.0] * J,
         "huge": 1e308, "tiny": 1e-300, "short": [1.0] * (J - 1), "empty": [],
         "deletion": None}
BOOL = {"integer": 1, "string": "true", "nan": NAN, "list": [True], "deletion": None}
STRING = {"number": 1.0, "nan": NAN, "bool": False, "list": ["quintic"], "empty": "",
          "unknown": "nowhere", "deletion": None}
KINDS = {
    "interpolator": STRING, "blend_acceleration": BLEND, "pass_through": BOOL,
    "max_velocity": PER_JOINT, "max_acceleration": PER_JOINT, "max_jerk": PER_JOINT,
    "velocity_scaling": NUMBER,
    "acceleration_scaling": NUMBER, "on_limit": STRING, "synchronize": BOOL,
    "max_duration": NUMBER, "allow_nonzero_velocity_at_trajectory_end": BOOL,
    "goal_position_tolerance": NUMBER, "max_points": INTEGER, "tip_frame": STRING,
    "max_linear_velocity": NUMBER, "max_linear_acceleration": NUMBER, "max_linear_jerk": NUMBER,
    "max_angular_velocity": NUMBER, "max_angular_acceleration": NUMBER,
    "max_angular_jerk": NUMBER,
    "ik_position_tolerance": NUMBER, "ik_orientation_tolerance": NUMBER,
    "singularity_threshold": NUMBER, "max_joint_step": NUMBER,
    "allow_partial_joints_goal": BOOL, "max_tracking_error": BLEND, "goal_time_tolerance": NUMBER,
}
# The abuses that are valid values (the README's ranges): all the others must be refused.
VALID = {("goal_position_tolerance", "zero"), ("goal_position_tolerance", "tiny"),
         ("singularity_threshold", "zero"), ("singularity_threshold", "tiny"),
         ("blend_acceleration", "zero"), ("blend_acceleration", "zero list"),
         ("tip_frame", "empty"), ("max_tracking_error", "zero"),
         ("max_tracking_error", "zero list"), ("max_tracking_error", "tiny"),
         ("max_tracking_error", "huge"), ("goal_time_tolerance", "zero"),
         ("goal_time_tolerance", "tiny")}


@pytest.fixture(scope="module")
def server():
    """The node from config/default.yaml, with one blend acceleration for every joint (for
    conftest's `harness`)."""
    process = start_server(arguments=["--params-file", str(ROOT / "config" / "default.yaml")],
                           blend_acceleration=5.0)
    yield process
    stop_server(process)


@pytest.fixture
def h(harness):
    return harness


def request(h, service, **fields):
    """Call one of the node's parameter services by type name (lazily created clients)."""
    from rcl_interfaces import srv
    kind = getattr(srv, service)
    clients = h.__dict__.setdefault("parameter_clients", {})
    key = (service, h.server)
    if key not in clients:
        name = "".join("_" + c.lower() if c.isupper() else c for c in service)[1:]
        clients[key] = h.node.create_client(kind, f"{h.server}/{name}")
    return h.call(clients[key], kind.Request(**fields))


def messages(pairs):
    from rclpy.parameter import Parameter
    return [Parameter(name, value=value).to_parameter_msg() for name, value in pairs]


def set_each(h, pairs):
    """SetParameters with these (name, value) pairs: one result each (rclpy sets them one by
    one, as ros2 param set and ros2 param load do)."""
    return request(h, "SetParameters", parameters=messages(pairs)).results


def dump(h):
    """What `ros2 param dump` does: list every name, get every value."""
    from rclpy.parameter import parameter_value_to_python
    names = list(request(h, "ListParameters").result.names)
    values = request(h, "GetParameters", names=names).values
    assert len(values) == len(names), "get_parameters answered without values"
    return {name: parameter_value_to_python(v) for name, v in zip(names, values)}


def succeeds(h, joint, delta):
    """A goal that moves `joint` by delta rad from where it is, timed from the limits."""
    k = PANDA.joint_names.index(joint)
    q0, _ = h.last_state()
    tag, final = h.send(h.goal([joint], [[q0[k] + delta]]))
    assert final is not None and final["event"] == "succeeded", h.client.events(tag)
    return tag


def test_the_table_is_what_the_node_declares(h):
    values = dump(h)
    assert set(values) == set(TABLE) | {"use_sim_time", "start_type_description_service"}
    assert all(v is not None for v in values.values())  # every one typed, none NOT_SET
    assert values["joint_names"] == list(PANDA.joint_names)
    assert values["max_velocity"] == PANDA.max_velocity.tolist()
    assert values["max_acceleration"] == PANDA.max_acceleration.tolist()
    assert values["initial_positions"] == PANDA.home.tolist()
    assert values["tip_frame"] == PANDA.tip_frame
    assert values["blend_acceleration"] == 5.0  # -p after --params-file wins
    descriptors = request(h, "DescribeParameters", names=sorted(TABLE)).descriptors
    assert {d.name: d.read_only for d in descriptors} == {n: s.read_only
                                                         for n, s in TABLE.items()}


def test_every_abuse_of_every_parameter_is_refused_by_name_and_harmless(h):
    assert set(KINDS) == {name for name, spec in TABLE.items() if not spec.read_only}
    before = dump(h)
    count = len(h.setpoints)
    for name, abuses in KINDS.items():
        refused = [(label, v) for label, v in abuses.items() if (name, label) not in VALID]
        for (label, value), result in zip(refused, set_each(h, [(name, v) for _, v in refused])):
            assert not result.successful, (name, label, value)
            assert name in result.reason, (name, label, result.reason)
        for label in abuses:
            if (name, label) in VALID:
                assert all(r.successful for r in set_each(h, [(name, abuses[label]),
                                                              (name, before[name])]))
    for name in READ_ONLY:  # even to the value it has, as ROS refuses read-only parameters
        result = set_each(h, [(name, before[name])])[0]
        assert not result.successful and name in result.reason and "read-only" in result.reason
    for name in ("", "max_velocty"):
        assert not set_each(h, [(name, 1.0)])[0].successful
    assert not set_each(h, [("use_sim_time", True)])[0].successful
    assert set_each(h, [("use_sim_time", False)])[0].successful
    # Refused atomically: a valid change together with a refused one changes nothing.
    result = request(h, "SetParametersAtomically", parameters=messages(
        [("interpolator", "linear"), ("max_velocity", [20.0] * J)])).result
    assert not result.successful and "max_velocity" in result.reason
    assert dump(h) == before
    # The node is unaffected: still streaming, and a goal after it all still succeeds.
    assert len(h.setpoints) > count
    succeeds(h, J1, 0.1)
    assert h.spin_until(lambda: len(h.setpoints) > count + 50, 10)


def test_limits_are_a_ceiling_at_run_time(h):
    urdf = PANDA.max_velocity.tolist()
    above = list(urdf)
    above[2] *= 1.001
    result = set_each(h, [("max_velocity", above)])[0]
    assert not result.successful
    assert J3 in result.reason and f"{urdf[2]:g}" in result.reason  # joint and ceiling
    result = set_each(h, [("max_acceleration", [500.0] * J)])[0]
    assert not result.successful and "15" in result.reason  # panda_joint1's 15 rad/s^2
    assert set_each(h, [("max_velocity", urdf)])[0].successful  # the ceiling itself is fine
    try:
        lowered = [0.5] * J
        assert set_each(h, [("max_velocity", lowered)])[0].successful
        tag = succeeds(h, J1, -0.6)  # timed from the limits: reaches the lowered limit
        _, _, qd = h.arrays(origin_ns=h.plan_start_ns(), since=0)
        assert 0.45 < np.abs(qd[:, 0]).max() <= 0.5 * (1 + 1e-9), tag
    finally:
        assert set_each(h, [("max_velocity", urdf)])[0].successful


def lspb_cruise_velocity(h, delta, duration):
    """Move joint 1 by delta rad in `duration` s with lspb: (the setpoints' top speed, the
    plan's acceleration at its start)."""
    q0, _ = h.last_state()
    tag, final = h.send(h.goal([J1], [[q0[0] + delta]], [duration]))
    assert final["event"] == "succeeded", h.client.events(tag)
    _, _, qd = h.arrays(origin_ns=h.plan_start_ns(), since=0)
    return np.abs(qd[:, 0]).max(), h.plans[-1].points[0].accelerations[0]


def blend_velocity(a, delta, duration):
    """The lecture's LSPB: blend time t_b = T/2 - sqrt(a^2 T^2 - 4 a |d|) / (2a), cruise a t_b."""
    t_b = duration / 2 - math.sqrt(a**2 * duration**2 - 4 * a * abs(delta)) / (2 * a)
    return a * t_b


def test_one_blend_acceleration_at_start_up_and_at_run_time(h):
    assert set_each(h, [("interpolator", "lspb")])[0].successful
    try:
        for value, a in ((None, 5.0), (3.0, 3.0), ([4.0], 4.0), ([2.0] + [5.0] * (J - 1), 2.0),
                         (0.0, PANDA.max_acceleration[0])):  # None: -p blend_acceleration:=5.0
            if value is not None:
                assert set_each(h, [("blend_acceleration", value)])[0].successful
            delta = 0.5 if h.last_state()[0][0] < 0.5 else -0.5
            top, start_acceleration = lspb_cruise_velocity(h, delta, 1.0)
            assert start_acceleration == pytest.approx(math.copysign(a, delta), rel=1e-9)
            assert top == pytest.approx(blend_velocity(a, delta, 1.0), rel=1e-9)
    finally:
        set_each(h, [("interpolator", "quintic"), ("blend_acceleration", 5.0)])


def test_a_dump_starts_the_same_node_and_loads_back(ros, h, tmp_path):
    changed = [("interpolator", "lspb"), ("max_velocity", [2.0] * J), ("max_points", 500),
               ("velocity_scaling", 0.5), ("tip_frame", "panda_link8")]
    original = dump(h)
    assert all(r.successful for r in set_each(h, changed))
    try:
        dumped = dump(h)
        assert all(dumped[name] == value for name, value in changed)
        path = tmp_path / "dump.yaml"
        path.write_text(yaml.safe_dump({"/**": {"ros__parameters": dumped}}))
        process = start_server("param_copy", arguments=["--params-file", str(path)])
        copy = Harness(ros, "/param_copy")
        try:
            copy.wait_ready()
            again = dump(copy)
            assert again == dumped
            assert {k: type(v) for k, v in again.items()} == {k: type(v)
                                                              for k, v in dumped.items()}
        finally:
            copy.destroy()
            output = stop_server(process)
        assert "Traceback" not in output
        # ros2 param load: each value set back; the read-only ones refused as ROS does.
        results = dict(zip(dumped, set_each(h, list(dumped.items()))))
        writable = {n for n in dumped if n in TABLE and not TABLE[n].read_only}
        assert {n for n, r in results.items() if r.successful} == writable | {"use_sim_time"}
        assert all("read-only" in results[n].reason
                   for n in READ_ONLY + ["start_type_description_service"])
    finally:
        assert all(r.successful for r in set_each(h, [(n, original[n]) for n, _ in changed]))
    assert dump(h) == original
