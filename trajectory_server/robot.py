"""Robot descriptions for planning: arm joints, their limits, a home pose and a tip frame.

`load_robot` reads one of the arm URDFs shipped by the ``example-robot-data`` wheel (by name, see
`ROBOT_NAMES`) or any URDF file (by path) with pinocchio. Numpy and pinocchio only, no ROS.
Units: radians, seconds (metres for prismatic joints).
"""

import importlib.metadata
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio

DEFAULT_MAX_JERK = 50.0
"""rad/s³, per joint, wherever the table below has no datasheet value: gentle (5 rad/s² builds
up in 0.1 s), as DEFAULT_MAX_ACCELERATION is. Replace it with the vendor's figure."""
DEFAULT_MAX_ACCELERATION = 5.0
"""rad/s², per joint, wherever the table below has no datasheet value (and for URDF paths).

URDFs carry no acceleration limits. 5 rad/s² is deliberately conservative: below the smallest
Franka Emika datasheet value (7.5 rad/s², joint 2), so planned motions stay gentle on any of these
arms. Replace it with the vendor's figure when it is known.
"""


class _RobotSpec(NamedTuple):
    urdf: str                  # relative to robot_urdf_directory()
    tip_frame: str | None      # None: the model's last frame
    home: tuple                # (J,) radians, strictly inside the limits
    max_acceleration: tuple | None  # (J,) rad/s²; None: DEFAULT_MAX_ACCELERATION for every joint
    max_jerk: tuple | None = None   # (J,) rad/s³; None: DEFAULT_MAX_JERK for every joint


# The one table of per-robot facts. Homes: panda is Franka's usual "ready" pose (q = 0 violates
# its joint-4 limit, upper -0.0698 rad); ur5/ur10 the usual elbow-up pose with the tool pointing
# down; kinova, xarm7 and z1 are hand-picked elbow-bent poses (0 is singular for xarm7: the arm is
# stretched straight up). test_robot.py checks that each home is strictly inside the limits and
# away from a singularity (smallest singular value of the tip Jacobian).
# Panda accelerations and jerks: Franka Emika datasheet ("Robot and interface specifications"),
# q̈_max and the joint jerk limit, 7500 rad/s³ for every joint (its controller refuses more).
_ROBOTS = {
    "panda": _RobotSpec("panda_description/urdf/panda.urdf", "panda_hand_tcp",
                        (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4),
                        (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0), (7500.0,) * 7),
    "ur5": _RobotSpec("ur_description/urdf/ur5_robot.urdf", "tool0",
                      (0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0), None),
    "ur10": _RobotSpec("ur_description/urdf/ur10_robot.urdf", "tool0",
                       (0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0), None),
    "kinova": _RobotSpec("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector",
                         (0.0, math.pi, math.pi / 2, 0.0, math.pi / 2, 0.0), None),
    "xarm7": _RobotSpec("xarm_description/urdf/xarm7.urdf", "link_eef",
                        (0.0, 0.0, 0.0, math.pi / 2, 0.0, math.pi / 2, 0.0), None),
    "z1": _RobotSpec("z1_description/urdf/z1.urdf", None,
                     (0.0, 1.5, -1.0, -0.54, 0.0, 0.0), None),
}

ROBOT_NAMES = tuple(_ROBOTS)
"""Names accepted by `load_robot`."""


@dataclass(frozen=True, eq=False)
class Robot:
    """An arm: its pinocchio model and, per actuated arm joint (model order), limits and home.

    Arrays are read-only. ``eq=False``: robots compare by identity (they hold numpy arrays).
    """

    name: str                     # a ROBOT_NAMES entry, or the URDF file stem for a path
    urdf_path: str
    model: pinocchio.Model = field(repr=False)  # the full model (fingers included)
    joint_names: tuple            # the actuated arm joints, in model order
    lower: np.ndarray             # (J,) position limits, radians; -inf for continuous joints
    upper: np.ndarray             # (J,) radians; +inf for continuous joints
    max_velocity: np.ndarray      # (J,) rad/s, from the URDF (inf where it has none)
    max_acceleration: np.ndarray  # (J,) rad/s², from the table above (URDFs have none)
    max_jerk: np.ndarray          # (J,) rad/s³, from the table above
    home: np.ndarray              # (J,) radians, strictly inside the limits
    tip_frame: str                # default end-effector frame

    def __post_init__(self):
        model = self.model
        joint_ids = []
        for name in self.joint_names:
            if not model.existJointName(name):
                raise ValueError(f"robot {self.name!r}: no joint {name!r} in the model")
            joint_id = model.getJointId(name)
            if model.joints[joint_id].nv != 1:
                raise ValueError(f"robot {self.name!r}: joint {name!r} is not a 1-DoF joint")
            joint_ids.append(joint_id)
        count = len(joint_ids)
        for array_name in ("lower", "upper", "max_velocity", "max_acceleration", "max_jerk",
                           "home"):
            values = np.array(getattr(self, array_name), dtype=float)
            if values.shape != (count,):
                raise ValueError(f"robot {self.name!r}: {array_name} has shape {values.shape}, "
                                 f"expected ({count},) for joints {self.joint_names}")
            values.setflags(write=False)
            object.__setattr__(self, array_name, values)
        for j, name in enumerate(self.joint_names):
            if not self.lower[j] < self.home[j] < self.upper[j]:
                raise ValueError(f"robot {self.name!r}: home {self.home[j]} rad of joint {name!r} "
                                 f"is not strictly inside its limits "
                                 f"[{self.lower[j]}, {self.upper[j]}]")
            if not (self.max_velocity[j] > 0 and self.max_acceleration[j] > 0):
                raise ValueError(f"robot {self.name!r}: joint {name!r} needs positive limits, "
                                 f"got velocity {self.max_velocity[j]} rad/s and acceleration "
                                 f"{self.max_acceleration[j]} rad/s²")
        if not model.existFrame(self.tip_frame):
            raise ValueError(f"robot {self.name!r}: no frame {self.tip_frame!r} in the model")

        # Where each arm joint sits in q, and which are continuous (q holds cos, sin).
        q_index = np.array([model.joints[i].idx_q for i in joint_ids], dtype=int)
        continuous = np.array([model.joints[i].nq == 2 for i in joint_ids], dtype=bool)
        # The rest of q: other 1-DoF joints (fingers) mid-range, anything else neutral.
        rest_q = pinocchio.neutral(model)
        for joint_id in range(1, model.njoints):  # 0 is the universe
            joint = model.joints[joint_id]
            if joint_id in joint_ids or joint.nq != 1:
                continue
            low = model.lowerPositionLimit[joint.idx_q]
            high = model.upperPositionLimit[joint.idx_q]
            if np.isfinite(low) and np.isfinite(high):
                rest_q[joint.idx_q] = (low + high) / 2
        object.__setattr__(self, "_q_index", q_index)
        object.__setattr__(self, "_continuous", continuous)
        object.__setattr__(self, "_rest_q", rest_q)

    def configuration(self, positions) -> np.ndarray:
        """Arm positions (J,) radians -> the full pinocchio configuration q (model.nq,).

        Continuous joints become (cos, sin); other joints (fingers) sit mid-range.
        """
        positions = np.asarray(positions, dtype=float)
        if positions.shape != (len(self.joint_names),):
            raise ValueError(f"robot {self.name!r}: positions have shape {positions.shape}, "
                             f"expected ({len(self.joint_names)},)")
        q = self._rest_q.copy()
        plain = ~self._continuous
        q[self._q_index[plain]] = positions[plain]
        angles = positions[self._continuous]
        q[self._q_index[self._continuous]] = np.cos(angles)
        q[self._q_index[self._continuous] + 1] = np.sin(angles)
        return q

    def arm_positions(self, q) -> np.ndarray:
        """Full configuration q (model.nq,) -> arm positions (J,) radians.

        Continuous joints come back as atan2(sin, cos), in (-pi, pi].
        """
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,):
            raise ValueError(f"robot {self.name!r}: q has shape {q.shape}, "
                             f"expected ({self.model.nq},)")
        positions = q[self._q_index]
        index = self._q_index[self._continuous]
        positions[self._continuous] = np.arctan2(q[index + 1], q[index])
        return positions


def robot_urdf_directory() -> Path:
    """The ``robots`` directory of the installed example-robot-data distribution."""
    distribution = importlib.metadata.distribution("example-robot-data")
    return Path(distribution.locate_file("cmeel.prefix/share/example-robot-data/robots"))


def load_robot(name_or_path) -> Robot:
    """A robot by name (one of `ROBOT_NAMES`) or from a URDF file path.

    A string that is not a robot name counts as a path if it ends in ``.urdf`` or contains a
    path separator. For a path: the name is the file stem, the tip frame the model's last frame,
    accelerations `DEFAULT_MAX_ACCELERATION`, and home 0 where 0 is strictly inside the limits,
    else the middle of the range. That rule does not guarantee a non-singular pose; the named
    robots have hand-picked homes. Raises ValueError for an unknown name, a missing or unparsable
    file, or a model without arm joints.
    """
    text = os.fspath(name_or_path)
    spec = _ROBOTS.get(text)
    if spec is None:
        if not (text.lower().endswith(".urdf") or "/" in text or os.sep in text):
            raise ValueError(f"unknown robot {text!r}: expected one of "
                             f"{', '.join(ROBOT_NAMES)}, or a path to a URDF file")
        path = Path(text)
        name = path.stem
    else:
        path = robot_urdf_directory() / spec.urdf
        name = text
    model = _build_model(path)

    joint_ids = _arm_joint_ids(model)
    if not joint_ids:
        raise ValueError(f"URDF file {path} has no arm joints")
    count = len(joint_ids)
    lower = np.full(count, -np.inf)
    upper = np.full(count, np.inf)
    max_velocity = np.empty(count)
    for j, joint_id in enumerate(joint_ids):
        joint = model.joints[joint_id]
        if joint.nq == 1:  # continuous joints (nq == 2) keep -inf/+inf
            lower[j] = model.lowerPositionLimit[joint.idx_q]
            upper[j] = model.upperPositionLimit[joint.idx_q]
        max_velocity[j] = model.velocityLimit[joint.idx_v]

    if spec is None:
        tip_frame = model.frames[model.nframes - 1].name
        home = np.zeros(count)
        outside = ~((lower < 0) & (0 < upper))
        home[outside] = (lower[outside] + upper[outside]) / 2
        max_acceleration = np.full(count, DEFAULT_MAX_ACCELERATION)
        max_jerk = np.full(count, DEFAULT_MAX_JERK)
    else:
        tip_frame = spec.tip_frame or model.frames[model.nframes - 1].name
        home = np.array(spec.home)
        max_acceleration = (np.full(count, DEFAULT_MAX_ACCELERATION)
                            if spec.max_acceleration is None else np.array(spec.max_acceleration))
        max_jerk = (np.full(count, DEFAULT_MAX_JERK) if spec.max_jerk is None
                    else np.array(spec.max_jerk))
    return Robot(name=name, urdf_path=str(path), model=model,
                 joint_names=tuple(model.names[i] for i in joint_ids),
                 lower=lower, upper=upper, max_velocity=max_velocity,
                 max_acceleration=max_acceleration, max_jerk=max_jerk, home=home,
                 tip_frame=tip_frame)


def _build_model(path: Path) -> pinocchio.Model:
    """The kinematic model of a URDF file (no geometry, so no meshes needed)."""
    if not path.is_file():
        raise ValueError(f"URDF file not found: {path}")
    try:
        return pinocchio.buildModelFromUrdf(str(path))
    except (ValueError, RuntimeError) as error:
        raise ValueError(f"cannot parse URDF file {path}: {error}") from error


def _arm_joint_ids(model: pinocchio.Model) -> list:
    """Ids of the actuated arm joints, in model order: movable, 1-DoF, not a finger/gripper."""
    joint_ids = []
    for joint_id in range(1, model.njoints):  # 0 is the universe (pinocchio reports nv = 1)
        joint = model.joints[joint_id]
        name = model.names[joint_id]
        if joint.nv == 0 or joint.shortname() == "JointModelFreeFlyer":
            continue
        if "finger" in name.lower() or "gripper" in name.lower():
            continue
        if joint.nv != 1:
            raise ValueError(f"joint {name!r} ({joint.shortname()}) has {joint.nv} degrees of "
                             f"freedom; arm joints must be revolute, continuous or prismatic")
        joint_ids.append(joint_id)
    return joint_ids
