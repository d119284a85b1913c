"""Bad input is refused before any work: one line naming the file, the field
and what is allowed, exit code 2, no traceback."""

import pytest

from dynmod_drake.app.cli import _run_line, main
from dynmod_drake.harness.runner import RunResult
from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR, load_scenario

JOINT_DIRECT = (EXPERIMENTS_DIR / "joint_direct.yaml").read_text()


def _file(tmp_path, text, name="bad"):
    path = tmp_path / f"{name}.yaml"
    path.write_text(text.replace("name: joint_direct", f"name: {name}"))
    return path


# (text replaced, its replacement, the field and what is allowed in the message)
BAD_VALUES = [
    ("duration: 20.0", "duration: .inf", "duration must be a finite number > 0, got inf"),
    ("duration: 20.0", "duration: .nan", "duration must be a finite number > 0, got nan"),
    ("duration: 20.0", "duration: -1.0", "duration must be a finite number > 0, got -1.0"),
    ("duration: 20.0", "duration: 0", "duration must be a finite number > 0, got 0.0"),
    ("q0: [0.0, 0.0, 0.0]", "q0: [.nan, 0.0, 0.0]", "q0 must be 3 finite numbers, got [nan, 0.0, 0.0]"),
    ("q0: [0.0, 0.0, 0.0]", "q0: [0.0, 0.0]", "q0 must be 3 finite numbers, got [0.0, 0.0]"),
    ("  Lambda: [0.5]", "  Lambda: [.nan]", "gains.Lambda must be 1 or 3 finite numbers > 0, got [nan]"),
    ("  Lambda: [0.5]", "  Lambda: [0.5, 0.5]",
     "gains.Lambda must be 1 or 3 finite numbers > 0, got [0.5, 0.5]"),
    ("    Lambda: [0.01]", "    Lambda: [-0.01]",
     "retuned.gains.Lambda must be 1 or 3 finite numbers > 0, got [-0.01]"),
    ("    period: 0.0005", "    period: 0.0", "robot.vendor.period must be a finite number > 0, got 0.0"),
    ("    period: 0.0005", "    period: 0.0003",
     "schedule.period must be a whole multiple of robot.vendor.period = 0.0003 s, got 0.02 s (66.6667 ticks)"),
    ("controller: joint_direct", "controller: joint_foo",
     "controller must be one of 'joint_direct', 'joint_composite', 'joint_composite_cf', "
     "'filter_regulation', 'observer_regulation', 'observer_tracking', got 'joint_foo'"),
    ("K_I: [15.0]", "K_I: [15.0, 1.0]", "robot.vendor.K_I must be 1 or 3 finite numbers > 0, got [15.0, 1.0]"),
    # the model's own fields: refused as such, before the model is loaded with them
    ("  task_frame: tool_tip", "  task_frame: tool_tip\n  hold: {joint3: .nan}", "robot.hold.joint3 must be a finite number, got nan"),
    ("  task_frame: tool_tip", "  task_frame: tool_tip\n  hold: {joint3: -.inf}",
     "robot.hold.joint3 must be a finite number, got -inf"),
    ("  task_frame: tool_tip", "  task_frame: tool_tip\n  base_pose: [0, 0, .nan, 0, 0, 0]",
     "robot.base_pose[2] must be a finite number, got nan"),
    ("  task_frame: tool_tip", "  task_frame: tool_tip\n  rotor_inertia: [0.6, .inf, 0.1]",
     "robot.rotor_inertia[1] must be a finite number, got inf"),
    ("\nextra_runs:\n", "\nextra_runs:\n  X: {gains: {Lambda: [.nan]}}\n",
     "extra_runs.X.gains.Lambda must be 1 or 3 finite numbers > 0, got [nan]"),
    ("\nextra_runs:\n", "\nextra_runs:\n  X: {law: {type: fancy}}\n",
     "extra_runs.X.law.type must be one of 'paper', 'robust', got 'fancy'"),
    ("\nextra_runs:\n", "\nextra_runs:\n  X: {schedule: {adaptation_period: -0.002}}\n",
     "extra_runs.X.schedule.adaptation_period must be a finite number >= 0, got -0.002"),
    ("\nextra_runs:\n", "\nextra_runs:\n  X: {schedule: {adaptation_period: 0.003}}\n",
     "schedule.period must be a whole multiple of schedule.adaptation_period = 0.003 s, got 0.02 s "
     "(6.66667 ticks) (in the run bad_X)"),
    ("fast_period: 0.002", "multirate_period: 0.0011\nfast_period: 0.002",
     "schedule.period must be a whole multiple of schedule.adaptation_period = 0.0011 s, got 0.02 s "
     "(18.1818 ticks) (in the run bad_multirate)"),
    ("\nextra_runs:\n", "\nextra_runs:\n  X: {gains: {law: robust}}\n",
     "the controller's fields are in sections gains, law, schedule and diagnostics now "
     "(docs/scenarios.md); move extra_runs.X.gains.law to extra_runs.X.law.type (dynmod convert FILE makes every "
     "move)"),
    ("fast_period: 0.002", "fast_period: 0.0011",
     "fast_period must be a whole multiple of robot.vendor.period = 0.0005 s, got 0.0011 s (2.2 ticks)"),
    # a field in the wrong section: where it is
    ("\nextra_runs:\n", "\nextra_runs:\n  X: {law: {type: robust, e_mod: 0.5}}\n",
     "unknown field 'extra_runs.X.law.e_mod' (valid: robust, type; a run's e_mod is law.robust.e_mod)"),
    ("\nextra_runs:\n", "\nextra_runs:\n  X: {schedule: {K_P: [1.0]}}\n",
     "unknown field 'extra_runs.X.schedule.K_P' (valid: adaptation_period, grid, jitter, jitter_seed, period; "
     "a run's K_P is robot.vendor.K_P)"),
    # a robust law's diagnostic on a run of the paper's law would not act
    ("\nextra_runs:\n", "\nextra_runs:\n  X: {diagnostics: {command_average: true}}\n",
     "diagnostics.command_average acts only with the robust law (law.type: robust); this run has law.type: "
     "paper (in the run bad_X)"),
    ("\nextra_runs:\n", "\nextra_runs:\n  X: {diagnostics: {robust_period: adaptation}}\n",
     "diagnostics.robust_period acts only with the robust law (law.type: robust); this run has law.type: "
     "paper (in the run bad_X)"),
]
APPENDED = [
    ("divergence_limit: -1.0", "divergence_limit must be a finite number > 0, got -1.0"),
    ("law: robust", "law: expected a mapping of the fields robust, type (e.g. law: {type: ...}), got 'robust'"),
    ("simulator: {max_step_size: 0.0}", "simulator.max_step_size must be a finite number > 0, got 0.0"),
    ("simulator: {max_step_size: -0.001}", "simulator.max_step_size must be a finite number > 0, got -0.001"),
    # Drake's SimulatorConfig is checked as the project's own sections are
    ("simulator: {max_step_size: fast}", "field 'simulator.max_step_size' must be a number, got 'fast'"),
    ("simulator: {use_error_control: 'yes'}", "field 'simulator.use_error_control' must be true or false, got 'yes'"),
    ("simulator: {bogus: 1}", "unknown field 'simulator.bogus' (valid: accuracy, integration_scheme, max_step_size, "
                              "publish_every_time_step, start_time, target_realtime_rate, use_error_control)"),
    ("max_step_size: 0.001", "unknown field 'max_step_size' (valid: aliases, baseline_q_r, controller, description, "
                             "desired, diagnostics, divergence_limit, duration, extra_runs, fast_period, faults, "
                             "figures, gains, hardware, kinematic_baseline, kinematics, law, multirate_period, name, "
                             "q0, retuned, robot, schedule, simulator, task_feedback; a run's max_step_size is "
                             "simulator.max_step_size)"),
    ("simulator: 5", "simulator: expected a mapping of the fields accuracy, integration_scheme, max_step_size, "
                     "publish_every_time_step, start_time, target_realtime_rate, use_error_control "
                     "(e.g. simulator: {integration_scheme: ...}), got 5"),
]


def _cases():
    for old, new, message in BAD_VALUES:
        assert JOINT_DIRECT.count(old) >= 1, old
        yield pytest.param(JOINT_DIRECT.replace(old, new, 1), message, id=new.strip())
    for line, message in APPENDED:
        yield pytest.param(JOINT_DIRECT + line + "\n", message, id=line)


@pytest.mark.parametrize("text, message", list(_cases()))
def test_a_bad_value_is_one_line_naming_the_file_and_field_exit_2(tmp_path, capsys, text, message):
    path = _file(tmp_path, text)
    out = tmp_path / "res"
    assert main(["reproduce", str(path), "--out", str(out), "--jobs", "1"]) == 2
    captured = capsys.readouterr()
    assert captured.err == f"dynmod: error: {path}: {message}\n"
    assert captured.out == ""                      # nothing ran
    assert not out.exists()                        # nothing made: the file is refused before --out


@pytest.mark.parametrize("written, value", [("010", None), ("-07", None), ("00", None), ("10", 10), ("0", 0),
                                            ("0x10", 16)])
def test_a_whole_number_with_a_leading_zero_is_refused(written, value):
    """YAML 1.1 reads 010 in base 8 (8): a seed written so would be another
    seed, silently; refused in one line at its place. Hexadecimal is as written."""
    from dynmod_drake.harness.scenarios import loads_scenario
    text = JOINT_DIRECT.replace("schedule:\n", f"schedule:\n  jitter_seed: {written}\n", 1)
    assert f"jitter_seed: {written}\n" in text
    if value is None:
        with pytest.raises(ValueError, match=rf"malformed YAML at line \d+, column \d+: {written} is a number in "
                                             "base 8 in YAML 1.1 .*write it without the leading zero"):
            loads_scenario(text)
    else:
        assert loads_scenario(text).schedule.jitter_seed == value


@pytest.mark.parametrize("written", ["2e-2", "2E-2", "+2e-2", "20e-3", "0.2e-1", ".2e-1", "2.0e-2"])
def test_an_exponent_without_a_dot_is_a_number(written):
    """YAML 1.2's floats (no dot, or an unsigned exponent) are the number they
    write, as in Drake's own loader: the same scenario as with 0.02."""
    from dynmod_drake.harness.scenarios import config_hash, loads_scenario
    assert JOINT_DIRECT.count("period: 0.02\n") == 1
    scn = loads_scenario(JOINT_DIRECT.replace("period: 0.02\n", f"period: {written}\n"))
    assert scn.schedule.period == 0.02 and config_hash(scn) == config_hash(loads_scenario(JOINT_DIRECT))
    with pytest.raises(ValueError, match="schedule.period must be a finite number > 0, got '2e-2x'"):
        loads_scenario(JOINT_DIRECT.replace("period: 0.02\n", "period: 2e-2x\n"))


def test_every_shipped_scenario_is_valid(monkeypatch):
    from conftest import example_robot_data
    monkeypatch.setenv("EXAMPLE_ROBOT_DATA", str(example_robot_data()))    # experiments/examples/panda.yaml
    for path in sorted(EXPERIMENTS_DIR.glob("*.yaml")) + sorted((EXPERIMENTS_DIR / "examples").glob("*.yaml")):
        load_scenario(path)


@pytest.mark.parametrize("argv, message", [
    (["--duration", "0"], "reproduce: argument --duration: must be a finite number of seconds > 0, got '0'"),
    (["--duration", "-2"], "reproduce: argument --duration: must be a finite number of seconds > 0, got '-2'"),
    (["--duration", "inf"], "reproduce: argument --duration: must be a finite number of seconds > 0, got 'inf'"),
])
def test_a_bad_duration_on_the_command_line_exits_2(capsys, argv, message):
    with pytest.raises(SystemExit) as exit_:
        main(["reproduce", "joint_direct"] + argv)
    assert exit_.value.code == 2
    assert capsys.readouterr().err == f"dynmod: error: {message} (see dynmod reproduce --help)\n"


def test_out_is_checked_before_the_first_run(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    assert main(["reproduce", "joint_direct_fast", "--out", str(a_file), "--duration", "0.1"]) == 2
    assert capsys.readouterr().err == f"dynmod: error: --out {a_file}: is a file, not a folder (give a folder)\n"
    below_a_file = a_file / "res"              # a folder that cannot be made (even as root)
    assert main(["reproduce", "joint_direct_fast", "--out", str(below_a_file), "--duration", "0.1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"dynmod: error: --out {below_a_file}: cannot write there") and err.count("\n") == 1
    assert main(["bench", "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err == f"dynmod: error: --out {tmp_path}: is a folder, not a file (give a file name)\n"


def test_debug_shows_the_traceback_and_keeps_the_exit_code(tmp_path, capsys):
    path = _file(tmp_path, JOINT_DIRECT.replace("duration: 20.0", "duration: -1.0"))
    assert main(["--debug", "reproduce", str(path), "--out", str(tmp_path / "res")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("Traceback (most recent call last):") and "InputError" in err
    assert err.splitlines()[-1].startswith("dynmod: error: ") and "duration must be a finite number > 0" in err


def test_a_diverged_runs_line_says_why():
    """A run that diverged before its second sample has "final 0" (its t = 0 sample): the line says
    what stopped it."""
    metrics = {"diverged": True, "diverged_at": 0.00942, "final_error": 0.0, "units": "deg",
               "max_error_last_5s": 0.0, "diverged_reason": "Detected NaN in the actuation input port."}
    line = _run_line(RunResult("r", metrics))
    assert line.startswith("diverged at 0.009 s") and line.endswith(
        "(diverged: Detected NaN in the actuation input port.)")
    assert "diverged:" not in _run_line(RunResult("r", dict(metrics, diverged=False, diverged_at=None)))


def test_warnings_reach_the_console_line():
    metrics = {"diverged": False, "diverged_at": None, "final_error": 1.0, "units": "deg",
               "max_error_last_5s": 2.0, "warnings": ["the Jacobian is singular at q0", "T Lambda tau^2 > 2"]}
    line = _run_line(RunResult("r", metrics))
    assert line.splitlines()[1] == "    warnings: the Jacobian is singular at q0 | T Lambda tau^2 > 2"
    assert len(_run_line(RunResult("r", dict(metrics, warnings=[]))).splitlines()) == 1


@pytest.mark.parametrize("field, message", [
    ("hold: {elbow: .nan}", "robot.hold.elbow must be a finite number, got nan"),
    ("hold: {elbow: .inf}", "robot.hold.elbow must be a finite number, got inf"),
    ("base_pose: [0, 0, 0, 0, 0, .nan]", "robot.base_pose[5] must be a finite number, got nan"),
    ("rotor_inertia: [.inf, 0.1]", "robot.rotor_inertia[0] must be a finite number, got inf"),
])
def test_a_model_field_that_is_not_finite_is_refused_as_such_before_the_model_is_loaded_with_it(
        tmp_path, capsys, field, message):
    """A file of one's own robot with every gain sized from the model (the model is loaded to size
    them): a joint held at NaN is not a "mass matrix not positive definite" of the model."""
    from pathlib import Path
    model = Path(__file__).parent / "data" / "two_link.urdf"
    path = _file(tmp_path, f"robot:\n  model: {model}\n  {field}\n")
    assert main(["reproduce", str(path), "--out", str(tmp_path / "res"), "--jobs", "1"]) == 2
    assert capsys.readouterr().err == f"dynmod: error: {path}: {message}\n"


def test_degrees_on_a_robot_with_a_prismatic_joint_is_refused_naming_the_joint(tmp_path, capsys):
    """``desired.degrees: true`` converts every joint's desired from degrees: a slide's metres would be
    scaled by pi/180 without a word."""
    from pathlib import Path
    text = (Path(__file__).parent / "data" / "two_link.urdf").read_text()
    assert '<joint name="elbow" type="revolute">' in text
    (tmp_path / "slide.urdf").write_text(text.replace('<joint name="elbow" type="revolute">',
                                                      '<joint name="elbow" type="prismatic">'))
    path = _file(tmp_path, f"robot:\n  model: {tmp_path / 'slide.urdf'}\n  vendor: {{type: pi_velocity, bandwidth: 2.0}}\n"
                           "desired: {bias: [10.0, 0.1], amplitude: [5.0, 0.0], omega: 1.0, degrees: true}\n")
    assert main(["reproduce", str(path), "--out", str(tmp_path / "res"), "--jobs", "1"]) == 2
    assert capsys.readouterr().err == (f"dynmod: error: {path}: desired.degrees: the joint elbow of "
                                       f"{tmp_path / 'slide.urdf'} is prismatic (desired in m); degrees applies to "
                                       "joint angles: give the desired in rad and m (degrees: false)\n")


def test_a_base_pose_for_a_model_that_attaches_its_root_itself_is_refused(tmp_path, capsys):
    """The UR10's file welds its base to the world: a base_pose would place nothing (the run was the
    same as without it, without a word)."""
    from dynmod_drake.models import ModelError, RobotModel, load_plant
    from dynmod_drake.harness.scenarios import EXPERIMENTS_DIR
    ur10 = str(EXPERIMENTS_DIR.parent / "models" / "ur10.urdf")
    path = _file(tmp_path, f"robot:\n  model: {ur10}\n  base_pose: [0, 0, 1, 3.14159, 0, 0]\n"
                           "  vendor: {type: pi_velocity, bandwidth: 2.0}\n")
    assert main(["reproduce", str(path), "--out", str(tmp_path / "res"), "--jobs", "1"]) == 2
    assert capsys.readouterr().err == (f"dynmod: error: {path}: robot.base_pose: {ur10} attaches every root body "
                                       "to the world itself: base_pose [0.0, 0.0, 1.0, 3.14159, 0.0, 0.0] would "
                                       "place none (leave it out)\n")
    with pytest.raises(ModelError, match="attaches every root body to the world itself"):
        load_plant(RobotModel(ur10, base_pose=[0, 0, 1, 0, 0, 0]))


def test_a_path_the_file_system_cannot_hold_is_bad_input_in_one_line_naming_where_it_is(tmp_path, capsys,
                                                                                       monkeypatch):
    """A name of more than 255 bytes in a path, on the command line (a scenario, --out, a model) or in
    a file (robot.model, an include, faults.controller_model): exit 2 and one line naming the argument
    or the field, as for a missing file (it was an OSError with exit 1)."""
    monkeypatch.chdir(tmp_path)
    long = "b" * 300
    (tmp_path / "m.yaml").write_text((EXPERIMENTS_DIR / "joint_direct.yaml").read_text().replace(
        "models/arm3.sdf", str(EXPERIMENTS_DIR.parent / "models" / "arm3.sdf")))
    (tmp_path / "model.yaml").write_text(f"name: p\nrobot: {{model: {long}.urdf}}\n")
    (tmp_path / "include.yaml").write_text((tmp_path / "m.yaml").read_text().replace(
        "\nextra_runs:\n", f"\nextra_runs:\n  a: {{include: {long}.yaml}}\n", 1))
    (tmp_path / "faults.yaml").write_text((tmp_path / "m.yaml").read_text() + f"faults: {{controller_model: {long}.urdf}}\n")
    for argv, named in ((["reproduce", long + ".yaml"], f"dynmod: error: {long}.yaml: cannot read the scenario file"),
                        (["reproduce", "joint_direct_kinematic", "--out", long], f"dynmod: error: --out {long}: "),
                        (["bench", "--out", long + ".json"], f"dynmod: error: --out {long}.json: a file name of 305 bytes"),
                        (["robots", long + ".urdf"], f"dynmod: error: model file not found: '{long}.urdf'"),
                        (["reproduce", "model.yaml"], "dynmod: error: model.yaml: robot.model: cannot load"),
                        (["reproduce", "include.yaml"], "dynmod: error: include.yaml: extra_runs.a.include: no file"),
                        (["reproduce", "faults.yaml"], "dynmod: error: faults.yaml: faults.controller_model: cannot load")):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith(named) and err.count("\n") == 1, (argv, err[:300])


def test_a_path_too_long_that_no_check_saw_is_still_one_line_and_exit_2(capsys, monkeypatch):
    """The last net: an OSError "File name too long" from anywhere in a command is bad input."""
    import errno
    from dynmod_drake.app import cli

    def too_long(_args):
        raise OSError(errno.ENAMETOOLONG, "File name too long", "c" * 300)
    monkeypatch.setattr(cli, "cmd_list", too_long)
    assert main(["list"]) == 2
    err = capsys.readouterr().err
    assert err == ("dynmod: error: a path longer than the file system allows (300 characters; a name in it of "
                   f"more than 255 bytes, or all of it more than 4096): {'c' * 60!r}...\n")
