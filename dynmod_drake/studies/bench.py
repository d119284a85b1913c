"""Performance benchmark (``dynmod bench``): every ratio measured in one run.

Closed-loop simulations of the main ``joint_direct`` run
(``experiments/joint_direct.yaml``) over the same bench duration, with the
scenario's simulator config and from the scenario's q(0):

* ``scenario``: the full recipe (outer loop, kinematic loop,
  closed-architecture robot), built with :func:`dynmod_drake.harness.runner.build`
  and run with its recording and divergence check
  (:func:`dynmod_drake.harness.runner.simulate`);
* ``robot``: the same ClosedArchitectureRobot alone, with a constant zero
  velocity command and no outer controller;
* ``plant``: the MultibodyPlant alone, with a constant zero actuation torque;
* ``nested``: the same recipe with the controller as one nested
  OuterLoopController Diagram (``build(scn, nested=True)``; the recipes add
  its systems to the root diagram), which measures what a Diagram level
  costs;
* ``kinematic``: the scenario's kinematic baseline (``joint_direct_kinematic``:
  the same kinematic loop and recording, a C++ hold instead of the dynamic
  loop), which splits the outer overhead into the part every outer loop in
  this diagram pays (a Python reference block, the recording) and the
  dynamic loop's own;
* ``robot_python_leaves`` / ``robot_cpp_leaves``: the robot-only run with
  IDLE_LEAVES idle leaves added (below);
* ``idle_update``: the full scenario with the dynamic loop's update replaced
  by a no-op (the same diagram, events and recording; the controller's state
  and command stay at their initial values, so the robot rests): the floor of
  this diagram whatever the update computes;
* ``regressor_update``: the same, with the update reduced to what any
  update of this controller must do: sample its inputs (measured state,
  q_r', q_r'') and evaluate Y_d at them (the result is dropped, the state
  held): the floor of any update that evaluates the regressor through
  Drake's kinematics.

Only the simulation is timed (not the build, nor ``Initialize``).
The runs are repeated ``repeats`` times, interleaved (every other repeat in
reverse order), split over ``processes`` fresh Python processes run one
after another (a process's memory layout shifts its costs as a whole, an
offset that repeats within one process share), and every ratio is the
median over the repeats of the ratio of the two runs of the same repeat,
taken back to back (paired: the machine's load, which varies from minute
to minute on a shared machine, is nearly the same for both); its spread
over the repeats is printed and written as
``NAME_spread`` = [min, 25th percentile, 75th percentile, max]. The wall times
are medians; the per-tick and per-step costs are medians of paired differences:

* ``plant_unit_s``: the plant unit, the wall time of 10 s of the bare plant
  (``plant_only_wall_s`` scaled to 10 s; :func:`plant_unit` measures it alone,
  for ``dynmod reproduce``),
* ``outer_overhead_ratio = scenario_wall_s / robot_only_wall_s`` (target <= 1.2),
* ``vendor_overhead_ratio = robot_only_wall_s / plant_only_wall_s`` (target <= 1.3),
* ``nested_overhead_ratio = nested_wall_s / robot_only_wall_s`` (no target) and
  ``diagram_level_us_per_step`` = (nested - scenario) / integrator steps,
* ``kinematic_overhead_ratio = kinematic_wall_s / robot_only_wall_s`` (no target),
  and ``dynamic_loop_us_per_tick`` = (scenario - kinematic) / ticks;
* ``idle_update_overhead_ratio = idle_update_wall_s / robot_only_wall_s``,
  ``update_us_per_tick`` = (scenario - idle_update) / ticks (what the update's
  numerics cost inside the simulation) and ``update_budget_us_per_tick`` =
  (1.2 robot_only - idle_update) / ticks (what they may cost for
  outer_overhead_ratio to meet its target; negative: unreachable);
* ``regressor_update_overhead_ratio = regressor_update_wall_s /
  robot_only_wall_s`` and ``regressor_update_us_per_tick`` =
  (regressor_update - idle_update) / ticks (what sampling the inputs and
  one Y_d cost inside the simulation); a ratio above 1.2 means that no
  update that evaluates Y_d this way can meet outer_overhead_ratio <= 1.2;
* ``python_leaf_us_per_step`` / ``cpp_leaf_us_per_step``: the cost per
  integrator step of one idle leaf (a Python LeafSystem with nothing declared,
  a C++ ConstantVectorSource), from the robot-only run with IDLE_LEAVES of them
  added.

Every system of a Diagram costs time at each integrator step whether or
not it has an event due (the leaf costs above); the rest of the outer
overhead is the work at the ticks, most of it the dynamic loop's update (the
regressor alone is ``yd_eval_us_arm3``). What these came to on this
project's machine: docs/performance.md and docs/drake_notes.md.

Also measured: the mean cost of one base-regressor evaluation
``DynamicRegressor(plant)(q, v, zeta, zeta_dot)`` on arm3 and on the UR10
(best of 5 batches of 200 calls at random states).
"""
import copy
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from ..models import ARM3_SDF, UR10_URDF, load_plant
from ..harness.recipes import add_robot
from ..harness.files import write_text
from ..control.regressors import DynamicRegressor
from ..harness.runner import build, make_simulator, simulate
from ..harness.scenarios import EXPERIMENTS_DIR, override, scenario_runs

SCENARIO_FILE = EXPERIMENTS_DIR / "joint_direct.yaml"
BENCH_DURATION = 4.0      # simulated seconds per run
BENCH_REPEATS = 48        # interleaved repeats; each ratio is the median of the repeats' paired ratios
BENCH_PROCESSES = 4       # the repeats split over this many fresh processes, run one after another
RUN_NAME = "joint_direct"

#: name -> (comparison, bound); "<=" / "<" checked against the measured value.
TARGETS = {
    "outer_overhead_ratio": ("<=", 1.2),
    "vendor_overhead_ratio": ("<=", 1.3),
    "yd_eval_us_ur10": ("<", 5000.0),
}


def bench_scenario(duration):
    """The main joint_direct Scenario with its duration set to ``duration``."""
    return override(scenario_runs(SCENARIO_FILE)[RUN_NAME], {"duration": float(duration)}, where="")


def _timed_advance(sim, duration):
    """(wall seconds of sim.AdvanceTo(duration), integrator steps taken)."""
    start = time.perf_counter()
    sim.AdvanceTo(duration)
    return time.perf_counter() - start, sim.get_num_steps_taken()


def time_scenario(scn, nested=False):
    """(wall seconds of the recorded run to scn.duration, integrator steps,
    outer ticks) for the full scenario, recording included (``runner.simulate``,
    as ``dynmod reproduce`` runs it); ``nested``: with the controller as one
    nested Diagram."""
    built = build(scn, nested=nested)
    sim = make_simulator(scn, built)
    start = time.perf_counter()
    simulate(sim, built, scn.duration)
    wall, steps = time.perf_counter() - start, sim.get_num_steps_taken()
    # Outer ticks = DynamicLoop updates taken. The SignalLog samples at the same
    # times (same period, offset 0), each before the updates due then; the
    # update due at t_end is left to a next step, so the ticks are the
    # samples strictly before t_end.
    times = built.signals.log(sim.get_context())["t"]
    ticks = int(np.count_nonzero(times < sim.get_context().get_time()))
    return wall, steps, ticks


def _no_update(self, context, discrete_state, T):
    """A DynamicLoop update that leaves the state as it is."""


def time_idle_update(scn):
    """(wall seconds, integrator steps) of the full scenario with the dynamic
    loop's update a no-op (patched on the class before the recipe builds it)."""
    from unittest import mock

    from ..control.dynamic import DynamicLoop
    with mock.patch.object(DynamicLoop, "_tick", _no_update):
        wall, steps, _ = time_scenario(scn)
    return wall, steps


def _regressor_only_update(self, context, discrete_state, T):
    """A DynamicLoop update that samples its inputs and evaluates Y_d at them,
    and leaves the state as it is."""
    qv = self._state.Eval(context)
    self._Y(qv[:self.n], qv[self.n:], *self.references(context))


def time_regressor_update(scn):
    """(wall seconds, integrator steps) of the full scenario with the dynamic
    loop's update reduced to sampling its inputs and one Y_d evaluation."""
    from unittest import mock

    from ..control.dynamic import DynamicLoop
    with mock.patch.object(DynamicLoop, "_tick", _regressor_only_update):
        wall, steps, _ = time_scenario(scn)
    return wall, steps


def time_kinematic(scn):
    """(wall seconds, integrator steps) of the scenario's kinematic baseline,
    recorded like the scenario."""
    kin = copy.deepcopy(scn)
    kin.kinematic_baseline = True
    wall, steps, _ = time_scenario(kin)
    return wall, steps


#: idle leaves added to the robot-only diagram to measure the per-step cost of a leaf
IDLE_LEAVES = 4


class _IdleLeaf(LeafSystem):
    """A Python leaf with no ports, state or events."""


def time_robot_only(scn, idle_leaf=None):
    """(wall seconds, integrator steps) of the ClosedArchitectureRobot
    alone, with a zero velocity command; with ``idle_leaf`` (a factory of
    systems) and IDLE_LEAVES such systems added, unconnected."""
    builder = DiagramBuilder()
    robot = add_robot(builder, scn, scn.schedule.period)
    command = builder.AddNamedSystem("zero_command", ConstantVectorSource(np.zeros(robot.n)))
    builder.Connect(command.get_output_port(), robot.GetInputPort("command"))
    for i in range(IDLE_LEAVES if idle_leaf else 0):
        builder.AddNamedSystem(f"idle_{i}", idle_leaf())
    diagram = builder.Build()
    sim = Simulator(diagram)
    ApplySimulatorConfig(scn.simulator, sim)
    root = sim.get_mutable_context()
    robot.set_initial_state(robot.GetMyMutableContextFromRoot(root), scn.q0,
                          holding=scn.robot.start_holding)
    sim.Initialize()
    return _timed_advance(sim, scn.duration)


def time_plant_only(scn):
    """(wall seconds, integrator steps) of the MultibodyPlant alone, with a
    constant zero actuation torque."""
    builder = DiagramBuilder()
    plant = load_plant(scn.robot.model, builder=builder)
    torque = builder.AddNamedSystem(
        "zero_torque", ConstantVectorSource(np.zeros(plant.num_actuators())))
    builder.Connect(torque.get_output_port(), plant.get_actuation_input_port())
    diagram = builder.Build()
    sim = Simulator(diagram)
    ApplySimulatorConfig(scn.simulator, sim)
    root = sim.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(root)
    plant.SetPositions(plant_context, np.asarray(scn.q0, float))
    plant.SetVelocities(plant_context, np.zeros(plant.num_velocities()))
    sim.Initialize()
    return _timed_advance(sim, scn.duration)


#: simulated seconds of the plant unit: the wall time of 10 s of the bare 3-DOF plant (RK3 at 0.5 ms,
#: no controller) measures the machine's speed of the day; ``dynmod reproduce`` reports in it
PLANT_UNIT_SECONDS = 10.0


def plant_unit(repeats=3):
    """Wall seconds of one plant unit now: the median of ``repeats`` runs of
    :func:`time_plant_only` over PLANT_UNIT_SECONDS of the bench scenario."""
    scn = bench_scenario(PLANT_UNIT_SECONDS)
    return float(np.median([time_plant_only(scn)[0] for _ in range(int(repeats))]))


def time_regressor(model_file, *, calls=200, batches=5, seed=0):
    """Mean microseconds of one base-regressor call (best of ``batches``
    batches of ``calls`` calls, each call at a different random state)."""
    Y = DynamicRegressor(load_plant(model_file))
    n = Y.n
    rng = np.random.default_rng(seed)
    states = [(rng.uniform(-np.pi, np.pi, n), rng.normal(size=n), rng.normal(size=n),
               rng.normal(size=n)) for _ in range(calls)]
    Y(*states[0])                                       # warm-up (caches, imports)
    best = math.inf
    for _ in range(batches):
        start = time.perf_counter()
        for s in states:
            Y(*s)
        best = min(best, time.perf_counter() - start)
    return 1e6 * best / calls


def _passes(name, value):
    if name not in TARGETS:
        return None
    op, bound = TARGETS[name]
    return value <= bound if op == "<=" else value < bound


def format_table(result):
    """The benchmark as a readable text table."""
    rows = [
        ("bench_sim_seconds", "s"), ("repeats", ""), ("processes", ""),
        ("scenario_wall_s", "s"), ("robot_only_wall_s", "s"), ("plant_only_wall_s", "s"), ("plant_unit_s", "s"),
        ("outer_ticks", ""), ("outer_us_per_tick", "us"),
        ("outer_overhead_ratio", ""), ("vendor_overhead_ratio", ""),
        ("nested_wall_s", "s"), ("nested_overhead_ratio", ""), ("diagram_level_us_per_step", "us"),
        ("kinematic_wall_s", "s"), ("kinematic_overhead_ratio", ""), ("dynamic_loop_us_per_tick", "us"),
        ("idle_update_wall_s", "s"), ("idle_update_overhead_ratio", ""), ("update_us_per_tick", "us"),
        ("update_budget_us_per_tick", "us"),
        ("regressor_update_wall_s", "s"), ("regressor_update_overhead_ratio", ""),
        ("regressor_update_us_per_tick", "us"),
        ("python_leaf_us_per_step", "us"), ("cpp_leaf_us_per_step", "us"),
        ("yd_eval_us_arm3", "us"), ("yd_eval_us_ur10", "us"),
    ]
    lines = [f"{'name':24s} {'value':>12s} {'unit':4s} {'target':>10s}  result",
             "-" * 62]
    for name, unit in rows:
        value = result[name]
        text = f"{value:12d}" if isinstance(value, int) else f"{value:12.4g}"
        if name in TARGETS:
            op, bound = TARGETS[name]
            target = f"{op} {bound:g}"
            verdict = "PASS" if _passes(name, value) else "FAIL"
        else:
            target, verdict = "-", ""
        spread = result.get(f"{name}_spread")
        if spread:
            verdict += f"  (repeats: {spread[0]:.3f}-{spread[3]:.3f}, middle half {spread[1]:.3f}-{spread[2]:.3f})"
        lines.append(f"{name:24s} {text} {unit:4s} {target:>10s}  {verdict}")
    lines.append("")
    lines.append("all runs (s): " + ", ".join(
        f"{k} [{', '.join(f'{w:.3f}' for w in result['runs'][k])}]" for k in result["runs"]))
    lines.append("integrator steps: " + ", ".join(
        f"{k} {v}" for k, v in result["integrator_steps"].items()))
    return "\n".join(lines)


def _paired(runs, a, b, f=lambda x, y: x / y):
    """f of the runs a and b of the same repeat (taken back to back), one value per repeat."""
    return [f(x, y) for x, y in zip(runs[a], runs[b])]


def _spread(values):
    """[min, 25th percentile, 75th percentile, max] of the paired values."""
    return [float(np.min(values)), float(np.percentile(values, 25)), float(np.percentile(values, 75)),
            float(np.max(values))]


TIMERS = (("scenario", None), ("robot_only", time_robot_only), ("plant_only", time_plant_only),
          ("nested", lambda s: time_scenario(s, nested=True)[:2]), ("kinematic", time_kinematic),
          ("robot_python_leaves", lambda s: time_robot_only(s, _IdleLeaf)),
          ("robot_cpp_leaves", lambda s: time_robot_only(s, lambda: ConstantVectorSource(np.zeros(1)))),
          ("idle_update", time_idle_update), ("regressor_update", time_regressor_update))


def measure(duration, repeats, first=0):
    """The timed runs of ``repeats`` repeats in this process, repeat ``first``
    first (every other repeat in reverse order): {"runs": name -> walls,
    "steps": name -> integrator steps, "ticks": outer ticks}."""
    scn = bench_scenario(duration)
    runs = {name: [] for name, _ in TIMERS}
    steps, ticks = {}, 0
    for i in range(first, first + repeats):
        for name, timer in (TIMERS if i % 2 == 0 else TIMERS[::-1]):
            if timer is None:
                wall, steps[name], ticks = time_scenario(scn)
            else:
                wall, steps[name] = timer(scn)
            runs[name].append(wall)
    return {"runs": runs, "steps": steps, "ticks": ticks}


def _measure_in_processes(duration, repeats, processes):
    """:func:`measure` split over ``processes`` fresh Python processes, one
    after another (never two at once): a process's memory layout shifts its
    Python-to-C++ costs as a whole, so repeats in one process share that
    offset and only repeats over several processes average it out."""
    import dynmod_drake
    package = str(Path(dynmod_drake.__file__).resolve().parent)
    root = str(Path(package).parent)
    counts = [repeats // processes + (p < repeats % processes) for p in range(processes)]
    merged, first = None, 0
    for count in counts:
        if not count:
            continue
        # this process's dynmod_drake first on the path (python -c puts the working folder first)
        code = (f"import json, sys; sys.path.insert(0, {root!r}); import dynmod_drake; "
                "from dynmod_drake.studies.bench import measure; "
                f"r = measure({float(duration)!r}, {count}, {first}); "
                "r['package'] = dynmod_drake.__path__[0]; print('BENCH_RESULT ' + json.dumps(r))")
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
        lines = [line for line in done.stdout.splitlines() if line.startswith("BENCH_RESULT ")]
        if done.returncode or not lines:
            tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
            raise RuntimeError(f"a bench process failed (exit code {done.returncode}): {tail}")
        part = json.loads(lines[-1][len("BENCH_RESULT "):])
        if str(Path(part.pop("package")).resolve()) != package:
            raise RuntimeError(f"a bench process imported another dynmod_drake than {package}")
        if merged is None:
            merged = part
        else:
            for name, walls in part["runs"].items():
                merged["runs"][name] += walls
        first += count
    return merged


def run_bench(out, *, duration=BENCH_DURATION, repeats=BENCH_REPEATS, processes=BENCH_PROCESSES):
    """Run the benchmark, print its table, write its JSON to ``out`` and
    return it as a dict (see the module docstring for the keys). The repeats
    run in ``processes`` fresh processes one after another (1: in this one)."""
    if not (duration > 0 and math.isfinite(duration)):
        raise ValueError(f"duration must be positive, got {duration!r}")
    if int(repeats) < 1:
        raise ValueError(f"repeats must be at least 1, got {repeats!r}")
    if int(processes) < 1:
        raise ValueError(f"processes must be at least 1, got {processes!r}")
    repeats, processes = int(repeats), min(int(processes), int(repeats))
    measured = (measure(duration, repeats) if processes == 1
                else _measure_in_processes(duration, repeats, processes))
    runs, steps, ticks = measured["runs"], measured["steps"], measured["ticks"]
    median = lambda values: float(np.median(values))                      # noqa: E731
    per_tick = lambda a, b: median(_paired(runs, a, b, lambda x, y: 1e6 * (x - y) / ticks))   # noqa: E731
    leaf_steps = IDLE_LEAVES * steps["robot_only"]
    ratios = {"outer_overhead_ratio": _paired(runs, "scenario", "robot_only"),
              "vendor_overhead_ratio": _paired(runs, "robot_only", "plant_only"),
              "nested_overhead_ratio": _paired(runs, "nested", "robot_only"),
              "kinematic_overhead_ratio": _paired(runs, "kinematic", "robot_only"),
              "idle_update_overhead_ratio": _paired(runs, "idle_update", "robot_only"),
              "regressor_update_overhead_ratio": _paired(runs, "regressor_update", "robot_only")}
    result = {
        "bench_sim_seconds": float(duration),
        "repeats": repeats,
        "processes": processes,
        "scenario": RUN_NAME,
        "scenario_wall_s": median(runs["scenario"]),
        "robot_only_wall_s": median(runs["robot_only"]),
        "plant_only_wall_s": median(runs["plant_only"]),
        "plant_unit_s": median(runs["plant_only"]) * PLANT_UNIT_SECONDS / float(duration),
        "outer_ticks": int(ticks),
        "outer_us_per_tick": per_tick("scenario", "robot_only"),
        "nested_wall_s": median(runs["nested"]),
        "diagram_level_us_per_step": median(_paired(runs, "nested", "scenario",
                                                    lambda x, y: 1e6 * (x - y) / steps["scenario"])),
        "kinematic_wall_s": median(runs["kinematic"]),
        "dynamic_loop_us_per_tick": per_tick("scenario", "kinematic"),
        "idle_update_wall_s": median(runs["idle_update"]),
        "update_us_per_tick": per_tick("scenario", "idle_update"),
        "update_budget_us_per_tick": median(_paired(
            runs, "robot_only", "idle_update",
            lambda r, i: 1e6 * (TARGETS["outer_overhead_ratio"][1] * r - i) / ticks)),
        "regressor_update_wall_s": median(runs["regressor_update"]),
        "regressor_update_us_per_tick": per_tick("regressor_update", "idle_update"),
        "python_leaf_us_per_step": median(_paired(runs, "robot_python_leaves", "robot_only",
                                                  lambda x, y: 1e6 * (x - y) / leaf_steps)),
        "cpp_leaf_us_per_step": median(_paired(runs, "robot_cpp_leaves", "robot_only",
                                               lambda x, y: 1e6 * (x - y) / leaf_steps)),
        "yd_eval_us_arm3": time_regressor(ARM3_SDF),
        "yd_eval_us_ur10": time_regressor(UR10_URDF),
        "targets": {k: f"{op} {bound:g}" for k, (op, bound) in TARGETS.items()},
        "runs": runs,
        "integrator_steps": steps,
    }
    for name, values in ratios.items():
        result[name] = median(values)
        result[f"{name}_spread"] = _spread(values)
    result["pass"] = {k: bool(_passes(k, result[k])) for k in TARGETS}
    print(format_table(result))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text(out, json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}")
    return result
