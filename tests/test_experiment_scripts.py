"""The measurement scripts of experiments/ that the docs quote, run as the docs say."""
import importlib.util
from pathlib import Path

import pytest

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def _script(name):
    spec = importlib.util.spec_from_file_location(name, EXPERIMENTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bench_step_times_the_scenario_as_dynmod_run_prepares_it(tmp_path, monkeypatch, capsys):
    f = tmp_path / "two_rate.yaml"
    f.write_text("name: two_rate\nduration: 0.2\n"
                 "desired: {bias: [0.5, 0, 0], amplitude: [0.2, 0.2, 0.2], omega: 3.14, phase: [0, 0, 0]}\n"
                 "law: {type: robust}\nschedule: {period: 0.02, adaptation_period: 0.004}\n")
    bench = _script("bench_step")
    timed = []

    class Runner(bench.ControllerRunner):
        def __init__(self, scn):
            timed.append(scn)
            super().__init__(scn)

    monkeypatch.setattr(bench, "ControllerRunner", Runner)
    bench.main([str(f), "--period", "0.002", "--duration", "0.1"])
    out = capsys.readouterr().out.splitlines()
    # the note of the two-rate run at the robot period, and the prepared scenario timed
    assert out[0] == ("note: schedule.adaptation_period set to the robot period 0.002 s (the laws adapt on "
                      "every measurement)")
    assert not any("Scenario(" in line for line in out)
    (scn,) = timed
    assert scn.schedule.adaptation_period == 0.002 and scn.hardware.robot_period == 0.002
    assert scn.duration == 0.1
    assert out[-2].startswith("two_rate, robot period 2 ms, 50 steps, wall per step: p50 ")
    with pytest.raises(SystemExit):
        bench.main([str(f), "--name", "nonesuch"])
    assert "--name nonesuch: no such run of" in capsys.readouterr().err
