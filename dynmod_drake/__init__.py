"""dynmod_drake: dynamic-modularity adaptive outer loops for robots whose joint
servo loop is closed by the vendor (Wang, Ren, Cheah, Xie, Lyu, IEEE TAC 2020).

The pieces a user wires (see the README's "Your own robot"):
:class:`OuterLoopController` (the controller Diagram; :class:`OuterLoop`,
the same systems added straight into a builder of yours), the simulated
:class:`ClosedArchitectureRobot`, the controller's configuration
(:class:`Gains`, :class:`LawConfig`, :class:`ScheduleConfig`,
:class:`DiagnosticsConfig`; :func:`sized_controller`: sized from the
model), :class:`Sinusoid` (:func:`swing`: the same swing of every joint),
:class:`RobotModel` (which joints of a model file are driven, held, ...)
and :func:`load_plant`.
"""

from .version import __version__  # noqa: E402,F401

from .control.controller import OuterLoop, OuterLoopController  # noqa: E402
from .models import RobotModel, load_plant  # noqa: E402
from .robot.closed import ClosedArchitectureRobot  # noqa: E402
from .control.config import DiagnosticsConfig, Gains, LawConfig, RobustLawConfig, ScheduleConfig  # noqa: E402
from .control.trajectories import Sinusoid, swing  # noqa: E402
from .control.sizing import sized_controller  # noqa: E402
