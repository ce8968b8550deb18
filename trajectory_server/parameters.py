"""The node's parameters: one declarative table, and everything made from it.

`TABLE` holds one `Spec` per parameter: name, type, default (a value, or `FromRobot`: resolved
at start-up from the robot), unit, whether it is fixed at start-up (read-only), its `Rule` and
a description. A rule is a pure function of the value and a small `Context` (the joints, the
robot's ceilings and frames) that returns a problem text or None; it never raises. The node
declares its parameters, checks them at start-up and at run time from this table; the README's
parameter table (`readme_table`) and config/default.yaml (`default_yaml`) are rendered from it,
and tests keep them equal (`python -m trajectory_server.parameters readme|yaml` prints them).

Values are what rclpy hands over: bool, int, float, str, lists of them, and None for a
deletion (type NOT_SET). No ROS imports.

Limits are a ceiling and have a floor: `max_velocity` is at most the URDF's velocity limit and
`max_acceleration` at most the robot's documented value, per joint; both at least
VELOCITY_FLOOR and ACCELERATION_FLOOR, and the scaling factors at least SCALING_FLOOR, so the
slowest effective limit is 1e-6 rad/s (or rad/s^2): a joint's whole range then takes ~1e7 s, a
finite duration that `max_duration` refuses (too_long) before anything is sampled.
"""

import array
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass

from .interpolation import METHODS

VELOCITY_FLOOR = 1e-3      # rad/s, the smallest max_velocity
ACCELERATION_FLOOR = 1e-3  # rad/s^2, the smallest max_acceleration and blend_acceleration
JERK_FLOOR = 1e-3          # rad/s^3, the smallest max_jerk
SCALING_FLOOR = 1e-3       # the smallest velocity_scaling and acceleration_scaling
ROS_PARAMETERS = ("use_sim_time", "start_type_description_service")
"""Parameters rclpy declares itself on every node."""
SIM_TIME_PROBLEM = "sim time is not supported: the setpoint stream runs on the system clock"
CARTESIAN_NUMBERS = ("max_linear_velocity", "max_linear_acceleration", "max_linear_jerk",
                     "max_angular_velocity", "max_angular_acceleration", "max_angular_jerk",
                     "ik_position_tolerance", "ik_orientation_tolerance",
                     "singularity_threshold", "max_joint_step")
"""The parameters that are fields of cartesian.CartesianSettings (floats)."""


class ParameterError(ValueError):
    """A start-up parameter the node cannot run with: the message names it."""

    def __init__(self, name, problem):
        super().__init__(f"parameter {name}: {problem}")
        self.name = name
        self.problem = problem


@dataclass(frozen=True)
class Context:
    """What the rules need to know of the robot: tuples per driven joint, in the node's order."""
    robot_joints: tuple = ()          # every arm joint of the robot, in model order
    joint_names: tuple = ()           # the joints the node drives
    velocity_ceiling: tuple = ()      # rad/s: the URDF's velocity limits (inf: none given)
    acceleration_ceiling: tuple = ()  # rad/s^2: the robot's documented values
    jerk_ceiling: tuple = ()          # rad/s^3: the robot's documented values
    lower: tuple = ()                 # rad, position limits (-inf, inf: continuous joints)
    upper: tuple = ()
    home: tuple = ()                  # rad
    tip_frame: str = ""               # the robot's default end-effector frame
    frames: frozenset = frozenset()   # every frame name of the robot model


def robot_context(robot, joint_names=None):
    """The Context of a robot.Robot driving `joint_names` (None: all its arm joints)."""
    names = tuple(robot.joint_names if joint_names is None else joint_names)
    index = [robot.joint_names.index(name) for name in names]

    def pick(values):
        return tuple(float(values[i]) for i in index)

    return Context(tuple(robot.joint_names), names, pick(robot.max_velocity),
                   pick(robot.max_acceleration), pick(robot.max_jerk), pick(robot.lower),
                   pick(robot.upper),
                   pick(robot.home), robot.tip_frame,
                   frozenset(frame.name for frame in robot.model.frames))


@dataclass(frozen=True)
class Rule:
    """What a parameter accepts: `text` says it (README), `check(value, context)` returns the
    problem with a value, or None."""
    text: str
    check: Callable

    def __call__(self, value, context):
        return self.check(value, context)


@dataclass(frozen=True)
class FromRobot:
    """A default resolved at start-up: `text` says from what (README), `resolve(context)`."""
    text: str
    resolve: Callable


@dataclass(frozen=True)
class Spec:
    """One parameter. `type` and `unit` are for people (README, descriptors); `rule` decides."""
    name: str
    type: str
    default: object      # a value, or FromRobot
    unit: str            # "" where the value has none
    read_only: bool      # fixed at start-up
    rule: Rule
    description: str

    def default_value(self, context):
        return self.default.resolve(context) if isinstance(self.default, FromRobot) \
            else self.default

    def problem(self, value, context):
        """Why `value` is not valid for this parameter, or None (None: a deletion)."""
        if value is None:
            return "cannot be unset (deleted): every parameter keeps a typed value"
        return self.rule(value, context)


# --- values ------------------------------------------------------------------------------------

def _shown(value):
    """A value for a message: its repr (cut at 60 characters) and its type."""
    text = repr(value)
    return f"{text[:57]}... ({type(value).__name__})" if len(text) > 60 else \
        f"{text} ({type(value).__name__})"


def _number(value):
    """An int or float (not a bool) as a float, else None. Huge ints become inf."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        return float(value)
    except OverflowError:
        return math.copysign(math.inf, value)


def _numbers(value):
    """A list of numbers as floats, else None."""
    if not isinstance(value, (list, tuple, array.array)):
        return None
    numbers = [_number(v) for v in value]
    return None if any(n is None for n in numbers) else numbers


def _one_or_more(value):
    """A number or a list of numbers as a list of floats, else None."""
    number = _number(value)
    return _numbers(value) if number is None else [number]


def per_joint(value, count):
    """A number, or a list of 1 or `count` numbers (valid), as a list of `count` floats."""
    numbers = _one_or_more(value)
    return numbers * count if len(numbers) == 1 else numbers


def _range_text(low, high, unit):
    return f"{low:g}..{high:g}{' ' + unit if unit else ''}"


# --- rules -------------------------------------------------------------------------------------

def real(low, high, unit=""):
    """A finite number in low..high (integers count)."""
    text = _range_text(low, high, unit)

    def check(value, context):
        number = _number(value)
        if number is None:
            return f"expected a number, got {_shown(value)}"
        if not math.isfinite(number):
            return f"{number} is not finite"
        if not low <= number <= high:
            return f"{number:g} is outside {text}"
        return None

    return Rule(text, check)


def integer(low, high):
    """An integer in low..high."""
    def check(value, context):
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            return f"expected an integer in {low}..{high}, got {_shown(value)}"
        return None

    return Rule(f"an integer {low}..{high}", check)


def _boolean(value, context):
    return None if isinstance(value, bool) else f"expected true or false, got {_shown(value)}"


BOOLEAN = Rule("true, false", _boolean)


def choice(*options):
    """One of these strings."""
    def check(value, context):
        if not isinstance(value, str) or value not in options:
            return f"expected one of {', '.join(options)}, got {_shown(value)}"
        return None

    return Rule(", ".join(options), check)


def _robot(value, context):
    if not isinstance(value, str) or not value:
        return f"expected a robot name or a URDF path, got {_shown(value)}"
    return None


def _path(value, context):
    return None if isinstance(value, str) else f"expected a path, got {_shown(value)}"


def _frame(value, context):
    if not isinstance(value, str):
        return f"expected a frame name, got {_shown(value)}"
    if value and value not in context.frames:
        return f"{value!r} is not a frame of the robot"
    return None


def _joint_names(value, context):
    if not isinstance(value, (list, tuple)) or not value or \
            not all(isinstance(v, str) for v in value):
        return f"expected a non-empty list of joint names, got {_shown(value)}"
    unknown = [name for name in value if name not in context.robot_joints]
    if unknown:
        return f"{unknown} not among the robot's joints {list(context.robot_joints)}"
    if len(set(value)) != len(value):
        return f"duplicates in {list(value)}"
    return None


def _count_problem(numbers, value, context, counts):
    """The problem with a list's type or length, or None."""
    if numbers is None:
        return f"expected a list of numbers, got {_shown(value)}"
    if len(numbers) not in counts:
        return (f"{len(numbers)} values; expected {' or '.join(map(str, counts))} "
                f"(joints {', '.join(context.joint_names)})")
    return None


def _within(numbers, context, floor, ceilings, unit, source):
    """The first joint whose value is not finite, below `floor` or above its ceiling."""
    for name, number, ceiling in zip(context.joint_names, numbers, ceilings):
        if not math.isfinite(number):
            return f"joint {name}: {number} is not finite"
        if number < floor:
            return f"joint {name}: {number:g} {unit} is below the floor {floor:g} {unit}"
        if number > ceiling:
            return (f"joint {name}: {number:g} {unit} is above the ceiling {ceiling:g} {unit} "
                    f"({source})")
    return None


def limit(floor, ceiling_field, unit, source):
    """One finite number per joint, in floor..the robot's ceiling for that joint."""
    def check(value, context):
        numbers = _numbers(value)
        return _count_problem(numbers, value, context, (len(context.joint_names),)) or \
            _within(numbers, context, floor, getattr(context, ceiling_field), unit, source)

    return Rule(f"per joint {floor:g} {unit}..{source}", check)


def _blend(value, context):
    numbers = _one_or_more(value)
    problem = _count_problem(numbers, value, context, (1, len(context.joint_names)))
    if problem or all(number == 0 for number in numbers):
        return problem
    return _within(per_joint(value, len(context.joint_names)), context, ACCELERATION_FLOOR,
                   context.acceleration_ceiling, "rad/s^2", "the robot's documented value")


def _tracking(value, context):
    numbers = _one_or_more(value)
    problem = _count_problem(numbers, value, context, (1, len(context.joint_names)))
    if problem:
        return problem
    bad = next((n for n in numbers if not (math.isfinite(n) and n >= 0)), None)
    return None if bad is None else f"{bad} is not a finite value >= 0 (0: off)"


def _topic(value, context):
    if not isinstance(value, str) or any(c.isspace() for c in value):
        return f"expected a topic name (or empty), got {_shown(value)}"
    return None


def _positions(value, context):
    numbers = _numbers(value)
    problem = _count_problem(numbers, value, context, (len(context.joint_names),))
    if problem:
        return problem
    for name, q, low, high in zip(context.joint_names, numbers, context.lower, context.upper):
        if not (math.isfinite(q) and low <= q <= high):
            return f"joint {name} at {q:g} rad is outside {low:g}..{high:g} rad"
    return None


# --- the table ---------------------------------------------------------------------------------

def _list(values):
    return [float(v) for v in values]


TABLE = {spec.name: spec for spec in (
    Spec("robot", "string", "panda", "", True, Rule("a robot name or a URDF path", _robot),
         "example-robot-data arm (panda, ur5, ur10, kinova, xarm7, z1) or a URDF path"),
    Spec("joint_names", "string[]",
         FromRobot("the robot's arm joints", lambda c: list(c.robot_joints)), "", True,
         Rule("joints of the robot, each once", _joint_names),
         "the joints driven, in this order"),
    Spec("rate_hz", "double", 100.0, "Hz", True, real(1.0, 10_000.0, "Hz"),
         "setpoint rate (1000 works)"),
    Spec("thread_priority", "integer", 50, "", True, integer(0, 99),
         "SCHED_FIFO priority of the setpoint thread where the system allows it (below); "
         "0: normal scheduling"),
    Spec("interpolator", "string", "quintic", "", False, choice(*METHODS, "auto"),
         "how goals are interpolated"),
    Spec("blend_acceleration", "double or double[1 or J]", 0.0, "rad/s^2", False,
         Rule(f"0, or per joint {ACCELERATION_FLOOR:g}..the robot's documented value", _blend),
         "lspb: the blends' acceleration magnitude, one value for every joint or one per joint; "
         "0: blend at max_acceleration (and stretch time to fit the blends)"),
    Spec("pass_through", "bool", False, "", False, BOOLEAN,
         "lspb: pseudo via points, so every waypoint is reached exactly at its time"),
    Spec("max_velocity", "double[J]",
         FromRobot("the URDF's", lambda c: _list(c.velocity_ceiling)), "rad/s", False,
         limit(VELOCITY_FLOOR, "velocity_ceiling", "rad/s", "the URDF's limit"),
         "velocity limit per joint"),
    Spec("max_acceleration", "double[J]",
         FromRobot("the robot's documented values (panda: Franka datasheet; others 5)",
                   lambda c: _list(c.acceleration_ceiling)), "rad/s^2", False,
         limit(ACCELERATION_FLOOR, "acceleration_ceiling", "rad/s^2",
               "the robot's documented value"),
         "acceleration limit per joint"),
    Spec("max_jerk", "double[J]",
         FromRobot("the robot's documented values (panda: Franka datasheet, 7500; others 50)",
                   lambda c: _list(c.jerk_ceiling)), "rad/s^3", False,
         limit(JERK_FLOOR, "jerk_ceiling", "rad/s^3", "the robot's documented value"),
         "jerk limit per joint (interpolator jerk_limited, and its brakes)"),
    Spec("velocity_scaling", "double", 1.0, "", False, real(SCALING_FLOOR, 1.0),
         "factor on max_velocity"),
    Spec("acceleration_scaling", "double", 1.0, "", False, real(SCALING_FLOOR, 1.0),
         "factor on max_acceleration"),
    Spec("on_limit", "string", "scale", "", False, choice("scale", "reject"),
         "scale: stretch time uniformly to fit the limits; reject: refuse the goal"),
    Spec("synchronize", "bool", True, "", False, BOOLEAN,
         "all joints start and stop together"),
    Spec("max_duration", "double", 600.0, "s", False, real(0.01, 3600.0, "s"),
         "the longest plan a goal may have (longer: rejected too_long)"),
    Spec("allow_nonzero_velocity_at_trajectory_end", "bool", False, "", False, BOOLEAN,
         "accept a last point with a velocity or acceleration (the joints then brake to rest "
         "within max_acceleration); false: rejected nonzero_end_velocity"),
    Spec("initial_positions", "double[J]",
         FromRobot("the robot's home pose", lambda c: _list(c.home)), "rad", True,
         Rule("per joint within its position limits", _positions),
         "start-up positions (panda home is Franka's \"ready\" pose; q = 0 violates its "
         "joint-4 limit)"),
    Spec("goal_position_tolerance", "double", 0.01, "rad", False, real(0.0, 0.1, "rad"),
         "how far a first point at time 0 may be from the current state (MoveIt's start "
         "tolerance is 0.01)"),
    Spec("allow_partial_joints_goal", "bool", True, "", False, BOOLEAN,
         "goals may name some of the joints (the others hold); false: rejected "
         "partial_joints"),
    Spec("max_points", "integer", 10_000, "", False, integer(1, 100_000),
         "the most points a goal may have"),
    Spec("tip_frame", "string",
         FromRobot("the robot's (below)", lambda c: c.tip_frame), "", False,
         Rule("a frame of the robot; empty: the robot's", _frame),
         "end-effector frame of Cartesian goals"),
    Spec("max_linear_velocity", "double", 0.25, "m/s", False, real(1e-3, 10.0, "m/s"),
         "Cartesian goals: tip speed"),
    Spec("max_linear_acceleration", "double", 1.0, "m/s^2", False, real(1e-3, 100.0, "m/s^2"),
         "Cartesian goals: tip acceleration"),
    Spec("max_linear_jerk", "double", 500.0, "m/s^3", False, real(1e-3, 100_000.0, "m/s^3"),
         "Cartesian goals, interpolator jerk_limited: tip jerk"),
    Spec("max_angular_velocity", "double", 1.0, "rad/s", False, real(1e-3, 20.0, "rad/s"),
         "Cartesian goals: tip angular speed"),
    Spec("max_angular_acceleration", "double", 4.0, "rad/s^2", False,
         real(1e-3, 200.0, "rad/s^2"), "Cartesian goals: tip angular acceleration"),
    Spec("max_angular_jerk", "double", 2000.0, "rad/s^3", False,
         real(1e-3, 200_000.0, "rad/s^3"),
         "Cartesian goals, interpolator jerk_limited: tip angular jerk"),
    Spec("ik_position_tolerance", "double", 1e-4, "m", False, real(1e-9, 0.01, "m"),
         "IK must reach every sample this closely"),
    Spec("ik_orientation_tolerance", "double", 1e-3, "rad", False, real(1e-9, 0.1, "rad"),
         "IK must reach every sample this closely"),
    Spec("singularity_threshold", "double", 0.01, "", False, real(0.0, 1.0),
         "smallest singular value of the 6xn tip Jacobian allowed along a Cartesian path"),
    Spec("max_joint_step", "double", 0.1, "rad", False, real(1e-4, math.pi, "rad"),
         "per sample of a Cartesian path: a larger joint change is a jump (rejected)"),
    Spec("joint_states_topic", "string", "", "", True, Rule("a topic; empty: none", _topic),
         "robot feedback: the measured sensor_msgs/JointState (e.g. /joint_states); the "
         "stream starts from it, goals wait for it (no_state); empty: no feedback"),
    Spec("joint_states_timeout", "double", 10.0, "s", True, real(0.0, 3600.0, "s"),
         "with feedback: warn when no measured state has come this long after start-up"),
    Spec("max_tracking_error", "double or double[1 or J]", 0.0, "rad", False,
         Rule("per joint or one value, >= 0; 0: off", _tracking),
         "with feedback: a running goal is aborted (tracking_error) and the joints brake when "
         "the measured position is farther from the setpoint"),
    Spec("action_monitor_rate", "double", 20.0, "Hz", True, real(0.1, 1000.0, "Hz"),
         "FollowJointTrajectory feedback and its tolerance checks"),
    Spec("state_publish_rate", "double", 50.0, "Hz", True, real(0.1, 1000.0, "Hz"),
         "~/controller_state"),
    Spec("goal_time_tolerance", "double", 1.0, "s", False, real(0.0, 3600.0, "s"),
         "with feedback: how long after its end a FollowJointTrajectory goal that gives no "
         "goal_time_tolerance may take to be within its goal_tolerance"),
    Spec("record", "bool", False, "", True, BOOLEAN, "record every topic to MCAP (below)"),
    Spec("record_path", "string", "", "", True,
         Rule("a file or folder; empty: the default", _path),
         "MCAP file or folder (empty: runs/trajectory_server_<UTC time>.mcap)"),
)}


def refusal(name, value, context):
    """Why setting parameter `name` to `value` at run time is refused ('<name>: <why>'), or
    None. rclpy refuses read-only parameters itself, before it asks."""
    if name == "use_sim_time":
        return None if value is False else f"use_sim_time: {SIM_TIME_PROBLEM}"
    spec = TABLE.get(name)
    if spec is None:
        return f"{name!r}: not a parameter of this node"
    problem = spec.problem(value, context)
    return None if problem is None else f"{name}: {problem}"


def unknown(names):
    """The names among `names` that are no parameter of the node (typos in overrides)."""
    return sorted(set(names) - set(TABLE) - set(ROS_PARAMETERS))


# --- what is rendered from the table -----------------------------------------------------------

def _yaml(value):
    """A value as YAML flow text (what ros2 param dump writes)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return value if value else "''"
    return repr(value)


def readme_table():
    """The README's parameter table (markdown)."""
    rows = ["| parameter | type | default | unit | allowed | meaning |",
            "|---|---|---|---|---|---|"]
    for spec in TABLE.values():
        default = spec.default.text if isinstance(spec.default, FromRobot) else \
            f"`{_yaml(spec.default)}`"
        meaning = spec.description + ("; fixed at start-up" if spec.read_only else "")
        cells = (f"`{spec.name}`", spec.type, default, spec.unit, spec.rule.text, meaning)
        rows.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return "\n".join(rows) + "\n"


def default_yaml():
    """config/default.yaml: every default as a ROS 2 params file; those resolved from the
    robot as comments."""
    lines = ["# trajectory_server parameters, as a ROS 2 params file (generated: python -m",
             "# trajectory_server.parameters yaml > config/default.yaml):",
             "#   trajectory_server --ros-args --params-file config/default.yaml",
             "# Units: radians, seconds. Commented out: resolved from the robot at start-up.",
             "/**:", "  ros__parameters:"]
    for spec in TABLE.values():
        if isinstance(spec.default, FromRobot):
            lines.append(f"    # {spec.name}: {spec.default.text}")
        else:
            lines.append(f"    {spec.name}: {_yaml(spec.default)}  # {spec.rule.text}"
                         + ("; fixed at start-up" if spec.read_only else ""))
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(readme_table() if sys.argv[1:] == ["readme"] else default_yaml(), end="")
