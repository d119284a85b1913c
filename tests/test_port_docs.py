"""Each block's ``.. pydrake_system::`` docstring names every port the block has."""
import inspect
import re

import pytest
from pydrake.systems.framework import Diagram

from dynmod_drake.harness.recipes import build
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario, override, variants


def documented_ports(cls):
    """The port names of a class's pydrake_system block (``a, b (when)`` and ``a or b`` lines split)."""
    for klass in cls.__mro__:
        doc = klass.__dict__.get("__doc__") or ""
        if ".. pydrake_system::" in doc:
            break
    else:
        return None
    names = set()
    for line in inspect.cleandoc(doc).split(".. pydrake_system::")[1].splitlines():
        item = re.match(r"\s*- (.*)$", line)
        if item:
            for name in re.split(r",| or ", re.sub(r"\([^)]*\)", "", item.group(1))):
                names.add(name.strip())
    return names


def blocks(system):
    yield system
    if isinstance(system, Diagram):
        for sub in system.GetSystems():
            yield from blocks(sub)


# runs that give the blocks their optional ports: jitter (jitter_seed), CF composite (the gains),
# the task-space controllers (observer, filter), a PID vendor, a flexible joint, faults, a voltage limit
RUNS = [("joint_composite_cf", {"schedule": {"jitter": 0.1}}),
        ("observer_tracking", {"schedule": {"jitter": 0.1}}),
        ("filter_regulation", {"schedule": {"jitter": 0.1}}),
        ("joint_direct_kinematic", {"schedule": {"jitter": 0.1}}),
        ("taskspace_pid", {}), ("flexible_soft", {}), ("joint_pid_kinematic", {}),
        ("observer_regulation", {"faults": {"task_noise": 1e-3, "task_delay": 1e-3, "drop_probability": 0.1,
                                            "joint_position_noise": 1e-3}}),     # the fault blocks
        ("joint_direct", {"robot": {"vendor": {"voltage_limit": [100.0]}}})]


@pytest.mark.parametrize("run, change", RUNS, ids=[r for r, _ in RUNS])
def test_every_port_of_a_documented_block_is_in_its_docstring(run, change):
    experiment = run.removesuffix("_kinematic")
    scn = override(variants(load_scenario(EXPERIMENTS_DIR / f"{experiment}.yaml"))[run], change, where="")
    diagram = build(scn, nested=True).diagram
    seen = 0
    for system in blocks(diagram):
        names = documented_ports(type(system))
        if not type(system).__module__.startswith("dynmod_drake") or names is None or any(n.startswith("<") for n in names):      # undocumented, or ports named by data
            continue
        seen += 1
        ports = ({system.get_input_port(i).get_name() for i in range(system.num_input_ports())}
                 | {system.get_output_port(i).get_name() for i in range(system.num_output_ports())})
        assert ports <= names, (type(system).__name__, sorted(ports - names))
    assert seen >= 3
