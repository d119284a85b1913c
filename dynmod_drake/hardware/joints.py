"""The robot's joints and the scenario's: a real UR has six joints; a
scenario may hold some of them (``robot.hold``: the UR10 experiment
holds the wrist at [0, -1.57, 0] rad), so the controller sees only the moving
ones. :class:`JointMap` converts between the two, and carries the model
file's position and velocity limits of the moving joints. The robot's full
vector is every joint of the file but the joints of a ``<mimic>`` pair
(which no robot command drives: a scenario holds both of them)."""
import warnings

import numpy as np

from ..models import ModelWarning, RobotModel, joint_names, load_model, load_plant, velocity_units


class JointMap:
    """Moving joints of a scenario inside the robot's full joint vector
    (``names``; ``full_plant``: the model with those joints free)."""

    def __init__(self, model, held_joints=None):
        model = RobotModel.of(model, held_joints)
        moving, info = load_model(model)
        coupled = {name: position for name, position in info["held"].items() if name in info["mimic"]}
        with warnings.catch_warnings():     # the moving model's load has said what the file lacks
            warnings.simplefilter("ignore", ModelWarning)
            full = load_plant(RobotModel(file=model.file, packages=model.packages, base_pose=model.base_pose,
                                         hold=coupled))
        self.full_plant = full
        self.names = joint_names(full)
        held = {name: position for name, position in info["held"].items() if name in self.names}
        self.moving_names = joint_names(moving)
        self.n_full, self.n = len(self.names), len(self.moving_names)
        self.moving = np.array([self.names.index(name) for name in self.moving_names], int)
        self.held = np.array([self.names.index(name) for name in held], int)
        self.held_values = np.array([float(held[name]) for name in held])
        self.position_lower = np.asarray(moving.GetPositionLowerLimits(), float)
        self.position_upper = np.asarray(moving.GetPositionUpperLimits(), float)
        self.velocity_limit = np.asarray(moving.GetVelocityUpperLimits(), float)
        self.units = velocity_units(moving)     # "deg" (revolute) or "m" (prismatic) per moving joint

    def reduce(self, full):
        """The moving joints' entries of a full joint vector."""
        return np.asarray(full, float)[self.moving]

    def expand(self, reduced, held_fill):
        """A full joint vector: the moving joints from ``reduced``, the held ones ``held_fill``."""
        out = np.empty(self.n_full)
        out[self.held] = held_fill
        out[self.moving] = reduced
        return out

    def full_q0(self, q0):
        return self.expand(q0, self.held_values)
