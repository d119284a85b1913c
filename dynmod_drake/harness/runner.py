"""Run one scenario: build its recipe, simulate, collect logs and metrics.

A run that diverges is a result, not a crash: its logs up to that time are
kept and its metrics say ``diverged: true``, when and why. A run stops when
its SignalLog finds the tracking error diverged (``EventStatus.Failed``,
the reason in the log), a block finds its state or inputs not finite
(DivergedError), or Drake fails once the state is no longer finite (e.g. a
NaN reaching the plant). A Drake failure while the state is still finite
(e.g. a model whose mass matrix is not positive definite) is not a
divergence: the run raises :class:`SimulationFailed` with Drake's message.
"""
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from ..control.controller import context_gains
from ..validation import DivergedError, GainConditionWarning
from ..models import joint_names, velocity_units
from .metrics import compute_metrics, limit_metrics, saturation_metrics
from .recipes import ERROR_KIND, apply_payload, build
from .recording import sample_monitor


class SimulationFailed(RuntimeError):
    """Drake stopped a run whose state was still finite: the model or the
    simulation failed, not the controller (a run that fails, not one that
    diverged)."""

    def __init__(self, time, reason):
        super().__init__(f"the simulation failed at t = {time:.4f} s with a finite state (the model or the "
                         f"simulation failed, it did not diverge): {' '.join(str(reason).split())}")
        self.time, self.reason = time, reason


def state_is_finite(context):
    """Whether every continuous and discrete state of ``context`` is a finite number."""
    if not np.all(np.isfinite(context.get_continuous_state_vector().CopyToVector())):
        return False
    return all(np.all(np.isfinite(context.get_discrete_state(i).CopyToVector()))
               for i in range(context.num_discrete_state_groups()))


@dataclass(eq=False)
class RunResult:
    """One run's ``name``, ``metrics`` and ``log``. Two results are equal
    (``==``) when every name, metric and logged value is, NaN equal to NaN
    (a diverged run's metrics hold NaN), arrays by shape and value."""
    name: str
    metrics: dict
    log: dict = field(default_factory=dict)    # name -> array (rows = samples), plus "t"

    def __eq__(self, other):
        if not isinstance(other, RunResult):
            return NotImplemented
        return self.name == other.name and _same(self.metrics, other.metrics) and _same(self.log, other.log)


def _same(a, b):
    """Whether ``a`` and ``b`` (dicts, lists, arrays, numbers, texts) hold equal values, NaN equal to NaN."""
    if isinstance(a, dict) or isinstance(b, dict):
        return isinstance(a, dict) and isinstance(b, dict) and a.keys() == b.keys() and all(
            _same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            return False
        return bool(np.array_equal(a, b, equal_nan=a.dtype.kind in "biufc" and b.dtype.kind in "biufc"))
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return (isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and len(a) == len(b)
                and all(_same(x, y) for x, y in zip(a, b)))
    flags = (bool, np.bool_)
    if isinstance(a, flags) or isinstance(b, flags):
        return isinstance(a, flags) and isinstance(b, flags) and bool(a) == bool(b)
    numbers = (int, float, np.integer, np.floating)
    if isinstance(a, numbers) and isinstance(b, numbers):
        return bool(a == b) or (a != a and b != b)
    if isinstance(a, str) and isinstance(b, str):
        return a == b
    return type(a) is type(b) and a == b


def set_initial_state(scn, built, context):
    """Put the robot of a built scenario at its q0 (at rest; held by its
    vendor with ``robot.start_holding``) in the root ``context``, at t = 0.
    The controller needs nothing: it starts from the measured state."""
    context.SetTime(0.0)
    robot_context = built.robot.GetMyMutableContextFromRoot(context)
    built.robot.set_initial_state(robot_context, scn.q0, holding=scn.robot.start_holding)


BUILT_CACHE_SIZE = 16      # the built diagrams a process keeps (built_for)
_built = {}                # structure_key -> (Built, the warnings its building raised)


def parameter_fields(scn):
    """The fields of ``scn`` (dotted paths) that a built diagram takes per
    Context: the controller's gains of ``control.controller.context_gains``
    (the dynamic loop's and the kinematic loop's, each a numeric parameter of
    its block; ``OuterLoop.set_gains``), and the jitter seed (the initial discrete state of the
    jittered blocks, ``OuterLoop.set_jitter_seed``; unused by a periodic
    schedule). Every other field is the diagram's structure, the simulated
    robot's hidden vendor and motor gains too: they are the matrices of the
    vendor's C++ ``LinearSystem``, and the same law with its gains in the
    Context costs more per simulated second than a new diagram costs to
    build (docs/drake_notes.md, "Gains in the Context")."""
    return ["schedule.jitter_seed"] + [f"gains.{name}" for name in context_gains(
        controller=scn.controller, vendor=scn.robot.vendor.type, kinematic_baseline=scn.kinematic_baseline,
        kinematics=scn.kinematics, task_feedback=scn.task_feedback)]


def structure_key(scn):
    """The identity of what :func:`~dynmod_drake.harness.recipes.build`
    builds for ``scn``: ``scenarios.config_hash`` with the
    :func:`parameter_fields` left out (two scenarios with one key differ
    only in values a context takes)."""
    import copy
    from .scenarios import config_hash
    bare = copy.deepcopy(scn)
    for path in parameter_fields(scn):
        *parents, name = path.split(".")
        obj = bare
        for part in parents:
            obj = getattr(obj, part)
        setattr(obj, name, [] if isinstance(getattr(obj, name), list) else 0)
    return config_hash(bare, context="structure")


def built_for(scn):
    """The built diagram of ``scn``'s structure (:func:`structure_key`):
    built once per process and kept (the last BUILT_CACHE_SIZE), so that a
    study whose cells differ only in :func:`parameter_fields` builds one
    diagram and gives each cell a context (:func:`run` with ``reuse``). The
    warnings its building raised are raised again at each use (a gain's own
    condition, GainConditionWarning, where the context gets its gains:
    :func:`set_parameters`)."""
    key = structure_key(scn)
    if key not in _built:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            built = build(scn)
        while len(_built) >= BUILT_CACHE_SIZE:
            _built.pop(next(iter(_built)))
        rewarned = any(f.startswith("gains.") for f in parameter_fields(scn))     # by set_gains
        _built[key] = (built, [w for w in caught if not (rewarned and issubclass(w.category, GainConditionWarning))])
    built, caught = _built[key]
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return built


def clear_built():
    """Forget the built diagrams :func:`built_for` keeps."""
    _built.clear()


def set_parameters(scn, built, context):
    """Give the root ``context`` of ``built`` (a diagram of ``scn``'s
    structure) ``scn``'s :func:`parameter_fields`: the jitter seed and the
    controller's gains (checked as its constructors check them)."""
    if not built.controller.schedule.periodic:
        built.controller.set_jitter_seed(context, scn.schedule.jitter_seed)
    if any(f.startswith("gains.") for f in parameter_fields(scn)):
        built.controller.set_gains(context, scn.gains)


def make_simulator(scn, built, *, initialize=True, on_sample=None, parameters=False):
    """A Simulator for a built scenario, initial state set, initialized
    (unless ``initialize`` is False: ``Initialize`` takes the first sample,
    which may already stop the run). ``on_sample(t, samples)``, if given, is
    called after each sample of the logged signals (a Simulator monitor,
    ``recording.sample_monitor``; e.g. a live view). With ``parameters``
    the context gets ``scn``'s :func:`parameter_fields` first (``built``
    from :func:`built_for`, of another scenario of the same structure)."""
    sim = Simulator(built.diagram)
    ApplySimulatorConfig(scn.simulator, sim)
    if parameters:
        set_parameters(scn, built, sim.get_mutable_context())
    set_initial_state(scn, built, sim.get_mutable_context())
    if on_sample is not None:
        sim.set_monitor(sample_monitor(built.signals, on_sample))
    if initialize:
        sim.Initialize()
    return sim


def simulate(sim, built, duration, scn=None):
    """Advance a built scenario's simulator to ``duration`` (its SignalLog
    records the logged signals; a RuntimeError when the run stops early: see
    :func:`stop_reason`; a ValueError for a ``duration`` before the current
    time). With ``scn`` and a payload fault, the payload is added at
    ``faults.payload_time``."""
    now = sim.get_context().get_time()
    if duration < now:
        raise ValueError(f"cannot advance backwards: duration = {duration} < current time {now}")
    f = scn.faults if scn is not None else None
    if f is not None and f.payload_mass and f.payload_time < duration:
        sim.AdvanceTo(max(f.payload_time, sim.get_context().get_time()))
        apply_payload(scn, built, sim.get_mutable_context())
    elif f is not None and f.payload_mass:
        warnings.warn(f"faults.payload_time ({f.payload_time:g} s) is not before the run's end ({duration:g} s): "
                      f"the payload of {f.payload_mass:g} kg never comes")
    sim.AdvanceTo(duration)


def stop_reason(built, sim, error):
    """(time, reason) of a run that ``error`` (raised by the simulation)
    stopped: the SignalLog's stop, a block's DivergedError, or the time of
    the context and Drake's message."""
    stop = built.signals.stop(sim.get_context())
    if stop is not None:
        return stop
    if isinstance(error, DivergedError):
        return error.time, error.reason
    return sim.get_context().get_time(), str(error)


def true_error(scn, log):
    """The tracking error from the true state (the logged ``state`` or
    ``x``), not from the faulty measurement the controller got."""
    if ERROR_KIND[scn.controller] == "task":
        return np.asarray(log["x"]) - np.asarray(log["x_d"])[:, :3]
    n = np.asarray(log["q_d"]).shape[1]
    return np.asarray(log["state"])[:, :n] - np.asarray(log["q_d"])


def collect_logs(built, sim):
    """The signals recorded in ``sim``'s context as arrays with one row per
    sample, and "t"."""
    return built.signals.log(sim.get_context())


def run(scn, on_sample=None, *, reuse=False):
    """Simulate a scenario for ``scn.duration`` seconds and return a RunResult
    (``on_sample``: see :func:`make_simulator`). With ``reuse`` the diagram
    is this process's of the same structure (:func:`built_for`), the
    scenario's gains set in a context of its own: the same run to the last
    bit. Warnings raised while building or simulating (e.g. a violated
    sampled-data condition) are recorded in the metrics, not raised."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = _run(scn, on_sample, built_for(scn) if reuse else None)
    result.metrics["warnings"] = sorted({str(w.message) for w in caught})
    return result


def run_named(path, name, duration=None):
    """Load the scenario file ``path`` and return the RunResult of its run
    ``name`` (``duration``: simulated seconds in place of the file's; a task
    of :mod:`dynmod_drake.harness.engine`)."""
    from .scenarios import at_duration, scenario_runs
    return run(at_duration(scenario_runs(path)[name], duration))


def run_many(jobs, *, processes=None):
    """RunResults of ``run_named`` for each job (scenario file, run name[,
    duration]), in order, on ``processes`` worker processes (default: one
    per core; one: in this process). A run that raises is a RuntimeError
    with its message, once every run is done."""
    from .engine import Task, run_tasks
    done = run_tasks([Task(f"{i}: {job[1]}", run_named, (str(job[0]),) + tuple(job[1:]))
                      for i, job in enumerate(jobs)], workers=processes, lines=False)
    errors = [f"{d.task.key}: {d.error}" for d in done if d.error]
    if errors:
        raise RuntimeError("; ".join(errors))
    return [d.value for d in done]


def _flag_physics(scn, plant, period, log, metrics, units):
    """What a real controller would flag, from the log after the run: the
    joint position and velocity limits of the model file (``joint_limits``)
    and the vendor's voltage limit (``voltage_saturated_fraction``); each
    also a warning."""
    if "state" in log and plant.num_positions() == plant.num_velocities():
        n = plant.num_velocities()
        state = np.asarray(log["state"], float)
        names = joint_names(plant)           # (nq = nv: one-dof joints, in the order of v)
        metrics["joint_limits"] = {}
        for kind, cols, lower, upper, rate in (
                ("position", slice(0, n), plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits(), ""),
                ("velocity", slice(n, 2 * n), plant.GetVelocityLowerLimits(), plant.GetVelocityUpperLimits(),
                 "/s")):
            lim = limit_metrics(state[:, cols], lower, upper, period=period, joint_units=units)
            lim["units"] += rate
            metrics["joint_limits"][kind] = lim
            if lim["seconds_outside"] > 0:       # each joint by its own excess, in its own unit
                each = ", ".join(f"{names[i]} by up to {lim['max_excess_per_joint'][i]:.3g} "
                                 f"{units[i] if units else 'deg'}{rate}" for i in lim["joints"])
                warnings.warn(f"joint {kind} limits of {scn.robot.model} exceeded for "
                              f"{lim['seconds_outside']:.3g} s: {each}")
    if "voltage" in log and scn.robot.vendor.voltage_limit:
        limit = np.resize(np.asarray(scn.robot.vendor.voltage_limit, float), log["voltage"].shape[1])
        fraction, per_joint = saturation_metrics(log["voltage"], limit)
        metrics["voltage_saturated_fraction"] = fraction
        metrics["voltage_saturated_fraction_per_joint"] = per_joint
        if fraction:
            warnings.warn(f"the vendor's voltage limit was active {100 * fraction:.3g}% of the time "
                          f"(per joint {[round(100 * f, 1) for f in per_joint]}%): the motors, not the "
                          "controller, limit the tracking")


def _run(scn, on_sample=None, built=None):
    reused = built is not None
    built = built or build(scn)
    sim = make_simulator(scn, built, initialize=False, on_sample=on_sample, parameters=reused)
    diverged, diverged_at, reason = False, None, ""
    start = None
    try:
        sim.Initialize()
        start = time.perf_counter()
        simulate(sim, built, scn.duration, scn)
    except RuntimeError as e:           # DivergedError included
        stop = built.signals.stop(sim.get_context())
        if stop is None and not isinstance(e, DivergedError) and state_is_finite(sim.get_context()):
            raise SimulationFailed(sim.get_context().get_time(), e) from None
        diverged = True
        diverged_at, reason = stop_reason(built, sim, e)
    wall = time.perf_counter() - (start or time.perf_counter())
    log = collect_logs(built, sim)
    if scn.faults.any() and len(log["t"]):
        # the metrics judge the true error; the controller's own (measured) one is kept
        log["error_measured"] = log["error"]
        log["error"] = true_error(scn, log)
    plant = built.robot.plant()
    units = velocity_units(plant)
    metrics = compute_metrics(
        log, error_kind=ERROR_KIND[scn.controller], duration=scn.duration,
        sim_seconds=sim.get_context().get_time(), wall_seconds=wall,
        diverged=diverged, diverged_at=diverged_at, reason=reason, first_period=scn.desired.period(),
        joint_units=units)
    metrics["joint_units"] = units
    _flag_physics(scn, plant, built.signals.period, log, metrics, units)
    dyn = built.controller.dynamic_loop
    if dyn is not None and "tau_hat" in log and len(log["t"]) > 1:
        # Sampled-data index (docs/sampled_data.md): the Euler-discretized
        # w_hat loop needs T Lambda_i tau_hat_i^2 < 2.
        tau = log["tau_hat"][1:]
        tau = tau[np.all(np.isfinite(tau), axis=1)]
        if tau.size:
            Lambda = dyn.gains(dyn.GetMyContextFromRoot(sim.get_context()))["Lambda"]
            metrics["sampled_data_index"] = float(np.max(dyn.period * Lambda * tau ** 2))
    if built.controller.sampled_data_index is not None:
        # observer: T (beta + gamma) lambda_max (< 2); filter: max |1 + T s| (< 1)
        metrics["kinematic_sampled_data_index"] = built.controller.kinematic_index(sim.get_context())
    _record_choices(scn, built, metrics)
    return RunResult(name=scn.name, metrics=metrics, log=log)


def _record_choices(scn, built, metrics):
    """What was chosen for the run that its file did not say: the vendor's
    gains sized for its bandwidth, the outer loop's gains sized from the
    model (with why), the rotor inertia assumed."""
    from .defaults import gains_sizing
    sizing = getattr(built.robot, "vendor_sizing", None)
    if sizing is not None:
        truth = built.robot.hidden_truth()
        metrics["vendor_sizing"] = dict(sizing, **{k: np.asarray(truth[k]).tolist() for k in ("K_P", "K_I", "K_D")
                                                   if k in truth})
    report = gains_sizing(scn)
    if report is not None:
        metrics["gains_sizing"] = report
    info = getattr(built.robot, "model_info", None)
    if info is not None:
        metrics["model"] = info
