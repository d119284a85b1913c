"""The README's example: the controller wired to a robot from a user's own
model file, in at most 20 lines (the same lines as
experiments/examples/own_robot.py), with the library's defaults; and a
diverged run in a user's own diagram stopped by the controller."""
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from conftest import example_robot_data
from dynmod_drake import ClosedArchitectureRobot, Gains, OuterLoopController, load_plant, swing
from dynmod_drake.validation import DivergedError

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "experiments" / "examples" / "own_robot.py"
UR10 = example_robot_data() / "robots" / "ur_description" / "urdf" / "ur10_robot.urdf"


def _code_lines(text):
    return [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith(("#", '"""'))]


def test_the_readme_shows_the_example_file():
    readme = (ROOT / "README.md").read_text()
    block = re.search(r"## Your own robot.*?```python\n(.*?)```", readme, re.S).group(1)
    assert block.strip() == EXAMPLE.read_text().strip()
    assert len(_code_lines(block)) <= 20


def test_the_example_tracks_on_a_ur10_of_example_robot_data_and_prints_what_the_readme_says():
    readme = (ROOT / "README.md").read_text()
    said = re.search(r"`python experiments/examples/own_robot.py \$EXAMPLE_ROBOT_DATA/(\S+) (\d+)`\s+prints `([^`]+)`",
                     readme)
    assert said and said.group(1) == "robots/ur_description/urdf/ur10_robot.urdf"
    out = subprocess.run([sys.executable, str(EXAMPLE), str(UR10), said.group(2)], capture_output=True, text=True,
                         timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == said.group(3)
    error = float(re.search(r"max \|q_i - q_d,i\| = ([0-9.]+) deg at t = ", out.stdout).group(1))
    assert error < 0.5        # deg; every joint swings by 2 x 0.25 rad = 28.6 deg


def _user_diagram(gains, **kwargs):
    urdf = str(ROOT / "tests" / "data" / "two_link.urdf")
    builder = DiagramBuilder()
    robot = builder.AddSystem(ClosedArchitectureRobot(load_plant(urdf)))
    controller = builder.AddSystem(OuterLoopController(controller="joint_direct", model=urdf, desired=swing([0.0, 0.0]),
                                                       gains=gains, **kwargs))
    builder.Connect(robot.GetOutputPort("state_measured"), controller.GetInputPort("state_measured"))
    builder.Connect(controller.GetOutputPort("command"), robot.GetInputPort("command"))
    return Simulator(builder.Build()), controller


def test_a_diverged_run_is_stopped_by_the_controller():
    """In a user's own diagram (no recorder): the paper's law with a Lambda
    far beyond its sampled-data bound blows up within a second and the
    Simulator stops with a DivergedError; a run whose error passes the
    controller's error limit (here set to 1e-3 rad) stops there, saying so."""
    simulator, _ = _user_diagram(Gains(Lambda=[1e4], Gamma_d=[1.0]))
    with pytest.raises(DivergedError) as e:
        simulator.AdvanceTo(30.0)
    assert e.value.time < 1.0
    simulator, controller = _user_diagram(Gains(), error_limit=1e-3)
    with pytest.raises(DivergedError, match=r"\|error\| = .* exceeds its error_limit 0.001") as e:
        simulator.AdvanceTo(30.0)
    error = controller.GetOutputPort("error").Eval(controller.GetMyContextFromRoot(simulator.get_context()))
    assert np.linalg.norm(error) > 1e-3 and e.value.time < 30.0
    with pytest.raises(ValueError, match="error_limit"):
        _user_diagram(Gains(), error_limit=-1.0)
