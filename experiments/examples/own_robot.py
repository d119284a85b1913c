"""The paper's controller on your own robot: python own_robot.py MODEL SECONDS [JOINT ...]"""
import sys

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from dynmod_drake import ClosedArchitectureRobot, OuterLoopController, RobotModel, load_plant, sized_controller, swing

model = RobotModel(sys.argv[1], joints=sys.argv[3:])  # the driven joints (default: all but mimic pairs); the others are held
plant = load_plant(model)
q0 = plant.GetDefaultPositions()
desired = swing(q0, lower=plant.GetPositionLowerLimits(), upper=plant.GetPositionUpperLimits())
builder = DiagramBuilder()
robot = builder.AddSystem(ClosedArchitectureRobot(plant))  # simulated: a hidden PI vendor loop sized for 10 Hz
controller = builder.AddSystem(OuterLoopController(        # the outer loop, its gains sized from the model
    controller="joint_direct", model=model, desired=desired, **sized_controller(model, desired)))
builder.Connect(robot.GetOutputPort("state_measured"), controller.GetInputPort("state_measured"))
builder.Connect(controller.GetOutputPort("command"), robot.GetInputPort("command"))
simulator = Simulator(builder.Build())
robot.set_initial_state(robot.GetMyMutableContextFromRoot(simulator.get_mutable_context()), q0, holding=True)
simulator.AdvanceTo(float(sys.argv[2]))
error = controller.GetOutputPort("error").Eval(controller.GetMyContextFromRoot(simulator.get_context()))
print(f"max |q_i - q_d,i| = {np.degrees(np.max(np.abs(error))):.3f} deg at t = {simulator.get_context().get_time():g} s")
