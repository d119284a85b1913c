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

from .version import __version__

#: the front door's names and the module each comes from, imported at first use (PEP 562), so
#: that ``import dynmod_drake.x`` and the command line start without pydrake and numba
_FRONT_DOOR = {
    "OuterLoop": "control.controller", "OuterLoopController": "control.controller",
    "RobotModel": "models", "load_plant": "models",
    "ClosedArchitectureRobot": "robot.closed",
    "DiagnosticsConfig": "control.config", "Gains": "control.config", "LawConfig": "control.config",
    "RobustLawConfig": "control.config", "ScheduleConfig": "control.config",
    "Sinusoid": "control.trajectories", "swing": "control.trajectories",
    "sized_controller": "control.sizing",
}
__all__ = ["__version__", *_FRONT_DOOR]


#: the package's modules and subpackages, also attributes at first use (``dynmod_drake.models``)
_PARTS = ("app", "control", "hardware", "harness", "models", "robot", "studies", "validation")


def __getattr__(name):
    import importlib
    if name in _PARTS:
        return importlib.import_module(f".{name}", __name__)      # (which makes it an attribute)
    if name not in _FRONT_DOOR:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_FRONT_DOOR[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_FRONT_DOOR) | set(_PARTS))
