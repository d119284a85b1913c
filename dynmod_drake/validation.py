"""Input checks shared by every layer, each raising ValueError with the name
of what was given and what is allowed; and DivergedError, what a block
raises when what it reads or holds is no longer a valid number.

Scenario files are checked field by field where they are read
(``harness.scenarios``); the blocks check their own arguments with these
functions, so a block built from Python gets the same messages.
"""
import math
import numbers
import re
import reprlib

import numpy as np


class GainConditionWarning(RuntimeWarning):
    """A gain violates a condition of the paper or of its sampled loop
    (condition (58) on K_c, T K1 < 2, the kinematic loop's sampled-data
    index), warned where the gain is given: at construction and where a
    Context gets its gains (the blocks' ``set_gains``)."""


class DivergedError(RuntimeError):
    """Raised inside a simulation when a run has diverged (non-finite values or
    an error beyond the scenario's limit)."""

    def __init__(self, time, reason):
        super().__init__(f"diverged at t = {time:.4f} s: {reason}")
        self.time = time
        self.reason = reason


def type_name(exc):
    """The name of an exception's type for a message: one named in lower case (``struct.error``,
    ``re.error``) with its module, so that a line does not read "error: ..."."""
    kind = type(exc)
    return kind.__name__ if kind.__name__[:1].isupper() else f"{kind.__module__}.{kind.__name__}"


def positive_scalar(name, value):
    """A positive finite number (bools refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return value


def count(name, value):
    """An integer >= 0 (bools refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
    return int(value)


def diagonal(name, value, n, *, allow_zero=False):
    """A diagonal gain as n positive (or, with ``allow_zero``, non-negative)
    finite numbers; a scalar is broadcast."""
    try:
        v = np.asarray(value, float).ravel()
    except (TypeError, ValueError):
        v = np.array([np.nan])
    if v.size == 1:
        v = np.full(n, v[0])
    ok = v >= 0 if allow_zero else v > 0
    if v.shape != (n,) or not np.all(np.isfinite(v)) or not np.all(ok):
        kind = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{name} must be a {kind} scalar or {n} {kind} finite numbers, got {value!r}")
    return v


def spd_matrix(name, value, n):
    """A symmetric positive definite n x n gain (scalar or vector: diagonal)."""
    G = np.asarray(value, float)
    if G.ndim < 2:
        return np.diag(diagonal(name, G, n))
    if (G.shape != (n, n) or not np.all(np.isfinite(G)) or not np.allclose(G, G.T)
            or np.any(np.linalg.eigvalsh(G) <= 0)):
        raise ValueError(f"{name} must be a symmetric positive definite {n}x{n} matrix")
    return G


def gain_vector(name, value, n=None):
    """A non-empty 1-D array of positive finite gains (no scalar: the joint
    count is taken from the gains); of length n if given."""
    if value is None:
        raise ValueError(f"{name} is required (a 1-D array of positive gains)")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be a 1-D array of positive finite numbers, got {value!r}") from err
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array (one diagonal gain per joint), "
                         f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or not np.all(arr > 0):
        raise ValueError(f"{name} must have positive finite entries, got {arr}")
    if n is not None and arr.size != n:
        raise ValueError(f"{name} has length {arr.size}, expected {n} (the length of the other gains)")
    return arr


def gains_of_one_length(**named):
    """({name: gain_vector}, n) for gain vectors that must share one length n."""
    out, n = {}, None
    for name, value in named.items():
        out[name] = gain_vector(name, value, n)
        n = out[name].size
    return out, n


def finite_matrix(name, value, n):
    """An n x n matrix of finite numbers."""
    M = np.asarray(value, dtype=float)
    if M.shape != (n, n) or not np.all(np.isfinite(M)):
        raise ValueError(f"{name} must be a finite {n} x {n} matrix, got shape {M.shape}")
    return M


def finite_vector(name, value, n):
    """n finite numbers."""
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        v = None
    if v is None or v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be {n} finite numbers, got {value!r}")
    return v


def per_joint(name, values, n):
    """A per-joint vector from one finite value (broadcast) or n of them."""
    v = np.asarray(values, float).ravel()
    if v.size == 1:
        v = np.full(n, v[0])
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must have 1 or {n} finite entries, got {list(np.atleast_1d(values))}")
    return v


def limit_vector(name, value, n):
    """None, or a positive limit per joint (a scalar or one entry is broadcast, as in a scenario file)."""
    if value is None:
        return None
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be None or positive numbers, got {value!r}") from err
    if arr.ndim <= 1 and arr.size == 1:
        arr = np.full(n, float(arr.ravel()[0]))
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have 1 or {n} entries, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or not np.all(arr > 0):
        raise ValueError(f"{name} must have positive finite entries, got {arr}")
    return arr


class InputError(ValueError):
    """A bad value in a file or on the command line: the message is one line
    naming where it is, the field and what is allowed (the command line shows
    it as is and exits with 2)."""


_SHOWN = reprlib.Repr()
_SHOWN.maxlevel, _SHOWN.maxlist, _SHOWN.maxtuple, _SHOWN.maxdict = 3, 8, 8, 6
_SHOWN.maxstring, _SHOWN.maxother, _SHOWN.maxlong = 60, 60, 40


def shown(value):
    """``value`` as a message shows it: its repr, shortened (at most a few
    levels and items, however large or deeply nested the value is)."""
    return " ".join(_SHOWN.repr(value).split())


def _range_text(low, high, low_open, high_open):
    if low is None and high is None:
        return "finite"
    if high is None:
        return f"> {low:g}" if low_open else f">= {low:g}"
    if low is None:
        return f"< {high:g}" if high_open else f"<= {high:g}"
    return f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"


def _in_range(x, low, high, low_open, high_open):
    return (math.isfinite(x)
            and (low is None or (x > low if low_open else x >= low))
            and (high is None or (x < high if high_open else x <= high)))


def checked_number(name, value, *, low=None, high=None, low_open=False, high_open=False, integer=False):
    """A finite number (an integer with ``integer``) in the given range, else
    an InputError saying what is allowed."""
    kind = "an integer" if integer else "a finite number"
    allowed = _range_text(low, high, low_open, high_open)
    ok = (not isinstance(value, bool) and isinstance(value, numbers.Integral if integer else numbers.Real)
          and _in_range(float(value), low, high, low_open, high_open))
    if not ok:
        what = kind if allowed == "finite" else f"{kind} {allowed}"
        raise InputError(f"{name} must be {what}, got {shown(value)}")
    return value


def _is_list(value):
    """A list, a tuple or a 1-D array (a 0-d array is one number, not a list of them)."""
    return isinstance(value, (list, tuple)) or (isinstance(value, np.ndarray) and value.ndim == 1)


def checked_numbers(name, values, *, lengths=None, low=None, high=None, low_open=False, high_open=False):
    """A list of finite numbers in the given range whose length is one of
    ``lengths`` (None: any), else an InputError saying what is allowed."""
    allowed = _range_text(low, high, low_open, high_open)
    what = "finite numbers" if allowed == "finite" else f"finite numbers {allowed}"
    if lengths:
        what = " or ".join(str(k) for k in sorted(set(lengths))) + " " + what
    ok = (_is_list(values) and (not lengths or len(values) in lengths)
          and all(not isinstance(v, bool) and isinstance(v, numbers.Real)
                  and _in_range(float(v), low, high, low_open, high_open) for v in values))
    if not ok:
        raise InputError(f"{name} must be {what}, got {shown(list(values) if isinstance(values, tuple) else values)}")
    return values


def checked_choice(name, value, choices):
    """One of ``choices``, else an InputError listing them."""
    if not isinstance(value, str) or value not in choices:
        raise InputError(f"{name} must be one of {', '.join(map(repr, choices))}, got {shown(value)}")
    return value


def checked_multiple(name, value, base, base_name):
    """``value`` a whole multiple (>= 1) of ``base`` (to 1e-6 of a tick), else an InputError."""
    ticks = value / base
    if ticks < 1 - 1e-9 or abs(ticks - round(ticks)) > 1e-6:
        raise InputError(f"{name} must be a whole multiple of {base_name} = {base:g} s, got {value:g} s "
                         f"({ticks:.6g} ticks)")
    return value


def checked_flag(name, value):
    """true or false (no number taken for one), else an InputError."""
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(f"{name} must be true or false, got {shown(value)}")
    return bool(value)


#: seeds are held exactly below 2^53 (a Drake numeric parameter is a double)
SEED_LIMIT = 2 ** 53


def checked_seed(name, value):
    """A seed: an integer in [0, 2^53), else an InputError (above 2^53 two
    seeds could be held as the same number)."""
    if (isinstance(value, bool) or not isinstance(value, numbers.Integral)
            or not 0 <= int(value) < SEED_LIMIT):
        raise InputError(f"{name} must be an integer in [0, 2^53), got {shown(value)}")
    return int(value)


#: a name that becomes a folder: letters, digits, '_', '-', '.', starting with a letter or a digit
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


def checked_name(name, value, *, max_length=100):
    """A name that is one folder name (a run's folder under --out): letters,
    digits, '_', '-' and '.', starting with a letter or a digit, at most
    ``max_length`` characters (no path, no '.' or '..', nothing hidden),
    else an InputError."""
    if not isinstance(value, str) or len(value) > max_length or not _NAME.fullmatch(value):
        raise InputError(f"{name} must be one folder name (letters, digits, '_', '-' and '.', starting with "
                         f"a letter or a digit, at most {max_length} characters), got {shown(value)}")
    return value


# ---------------------------------------------------------------------------
# the outer loop's gains and its desired trajectory: one set of checks for the
# scenario loader and the constructors (the same messages from a file and from Python)
# ---------------------------------------------------------------------------
POSITIVE, NON_NEGATIVE, FINITE = dict(low=0.0, low_open=True), dict(low=0.0), {}
PROBABILITY = dict(low=0.0, high=1.0, high_open=True)


class Rules(dict):
    """A table of field checks, {field: check(path, value, n)} (``n``: the
    number of joints, None if unknown), of the type ``type_name``."""

    def __init__(self, type_name, rules):
        super().__init__(rules)
        self.type_name = type_name


def check_fields(where, obj, rules, n=None, *, partial=False):
    """Check the fields of ``obj`` named in ``rules``, each path
    ``where.field``; with ``partial``, unset fields (None or an empty list)
    are skipped. An object without one of the fields is an InputError
    naming ``where``."""
    for name, rule in rules.items():
        if not hasattr(obj, name):
            raise InputError(f"{where} must be a {rules.type_name} (it has no field {name!r}), got {shown(obj)}")
        value = getattr(obj, name)
        if partial and (value is None or (isinstance(value, (list, tuple)) and not len(value))):
            continue
        rule(f"{where}.{name}" if where else name, value, n)
    return obj


def number(integer=False, **limits):
    """A rule: one number in a range (``integer``: a whole number)."""
    return lambda path, value, n: checked_number(path, value, integer=integer, **limits)


def seed():
    """A rule: a seed (:func:`checked_seed`)."""
    return lambda path, value, n: checked_seed(path, value)


def flag():
    """A rule: true or false."""
    return lambda path, value, n: checked_flag(path, value)


def choice(*choices, empty=False):
    """A rule: one of ``choices`` (``empty``: or "", meaning unset)."""
    return lambda path, value, n: None if empty and value == "" else checked_choice(path, value, choices)


def text():
    """A rule: a string."""
    def rule(path, value, n):
        if not isinstance(value, str):
            raise InputError(f"{path} must be a string, got {shown(value)}")
    return rule


def numbers_of(*lengths, joints=None, optional=False, **limits):
    """A rule: a list of numbers in a range of one of ``lengths`` entries
    (``joints``: "each" for one per joint, "per_joint" for 1 or one per
    joint, once the number of joints is known; ``optional``: an empty list
    allowed)."""
    def rule(path, value, n):
        if optional and _is_list(value) and not len(value):
            return
        allowed = lengths or None
        if joints and n:
            allowed = (n,) if joints == "each" else (1, n)
        elif joints and _is_list(value) and not len(value):
            raise InputError(f"{path} must be {'one' if joints == 'each' else '1 or one'} finite number "
                             "per joint, got []")
        checked_numbers(path, value, lengths=allowed, **limits)
    return rule


#: the checks of every field of the outer loop's configuration (``control.config``), by section
#: and field name: the paper's gains (``Gains``)
GAIN_RULES = Rules("Gains", {
    **{name: numbers_of(joints="per_joint", **POSITIVE)
       for name in ("Lambda", "Lambda_I", "Lambda_P", "K_c", "w_I0", "w_P0")},
    # the a_d_hat law's gain: 1 or one per base parameter of the model (their count is checked
    # where it is known: the scenario loader's runs, the dynamic loop)
    "Gamma_d": numbers_of(**POSITIVE),
    "w0": numbers_of(joints="per_joint"),
    "a_d0": numbers_of(optional=True),
    "w_I_floor": number(**POSITIVE), "coulomb_columns": flag(),
    "alpha_bar": number(**POSITIVE), "gamma0": number(**NON_NEGATIVE), "lambda_f": number(**POSITIVE),
    "lambda1": number(**NON_NEGATIVE), "lambda2": number(**NON_NEGATIVE), "lambda3": number(**NON_NEGATIVE),
    "Lambda_bar": number(**POSITIVE), "Gamma_bar": number(**POSITIVE), "Lambda_I_bar": number(**POSITIVE),
    "K1": numbers_of(1, 3, **POSITIVE), "K2": numbers_of(1, 3, **POSITIVE), "alpha": number(**POSITIVE),
    "beta": number(**POSITIVE), "gamma": number(**POSITIVE), "Gamma_k": numbers_of(1, 3, **POSITIVE),
    "a_k0": numbers_of(3), "a_k_min": numbers_of(3, optional=True), "a_k_max": numbers_of(3, optional=True),
    "a_k_projection": flag(),
})
#: the law (``LawConfig``) and the robust law's settings (``RobustLawConfig``)
LAW_RULES = Rules("LawConfig", {"type": choice("paper", "robust")})
ROBUST_LAW_RULES = Rules("RobustLawConfig", {
    "e_mod": number(**NON_NEGATIVE), "kappa": number(low=1.0), "step_order": number(integer=True, low=1),
    "w_floor": number(**NON_NEGATIVE), "dead_zone": number(**NON_NEGATIVE), "a_d_bound": number(**NON_NEGATIVE),
    "kinematic_normalization": flag(),
})
#: the tick schedule (``ScheduleConfig``)
SCHEDULE_RULES = Rules("ScheduleConfig", {
    "period": number(**POSITIVE), "jitter": number(**PROBABILITY), "jitter_seed": seed(),
    "grid": number(**NON_NEGATIVE), "adaptation_period": number(**NON_NEGATIVE),
})
#: the diagnostics (``DiagnosticsConfig``)
DIAGNOSTICS_RULES = Rules("DiagnosticsConfig", {
    "average_tau": number(**NON_NEGATIVE), "command_average": flag(), "skip_late": flag(),
    "law_integration": choice("euler", "exact"), "robust_period": choice("outer", "adaptation"),
    "regressor_columns": choice("all", "rigid_body"), "freeze_estimates": flag(),
})


def check_gains(where, gains, n=None, *, partial=False):
    """Every field of a ``Gains`` (or, ``partial``, of its overrides: unset
    fields skipped): ranges, names, lengths (``n`` joints: the per-joint
    lists have 1 or n entries), and the relation between fields that every
    run needs (the a_k box). An InputError naming ``where.field`` for the
    first that is not allowed."""
    check_fields(where, gains, GAIN_RULES, n, partial=partial)
    if partial:
        return gains
    if gains.a_k_min and gains.a_k_max and not all(lo <= hi for lo, hi in zip(gains.a_k_min, gains.a_k_max)):
        raise InputError(f"{where}.a_k_min must be <= {where}.a_k_max entry by entry, got {shown(gains.a_k_min)} "
                         f"and {shown(gains.a_k_max)}")
    return gains


def check_law(where, law, *, partial=False):
    """A ``LawConfig`` and its robust settings (``partial``: of changes, unset fields skipped)."""
    check_fields(where, law, LAW_RULES, partial=partial)
    if getattr(law, "robust", None) is not None:
        check_fields(f"{where}.robust", law.robust, ROBUST_LAW_RULES, partial=partial)
    return law


def check_schedule(where, schedule, *, partial=False):
    """A ``ScheduleConfig`` (``partial``: of changes, unset fields skipped),
    its tick grid finer than its jitter and its adaptation period (two
    rates) a whole fraction of its period, or with jitter of its grid."""
    check_fields(where, schedule, SCHEDULE_RULES, partial=partial)
    if not partial:
        a, period = schedule.adaptation_period, schedule.period
        two_rate = a and abs(a - period) > 1e-12 * period
        grid = schedule.grid or (a if two_rate else 0.0)
        check_tick_grid(where, period, schedule.jitter, grid)
        if two_rate:
            checked_multiple(f"{where}.grid" if schedule.jitter else f"{where}.period",
                             grid if schedule.jitter else period, a, f"{where}.adaptation_period")
    return schedule


def check_diagnostics(where, diagnostics, *, partial=False):
    """A ``DiagnosticsConfig`` (``partial``: of changes, unset fields skipped)."""
    return check_fields(where, diagnostics, DIAGNOSTICS_RULES, partial=partial)


#: the diagnostics that act only with the robust law, and their values when off
ROBUST_DIAGNOSTICS = (("command_average", False), ("skip_late", False), ("robust_period", "outer"))


def check_robust_diagnostics(where, diagnostics, law_type):
    """The robust law's diagnostics are refused with another law (they
    would not act)."""
    if law_type == "robust":
        return
    for name, off in ROBUST_DIAGNOSTICS:
        if getattr(diagnostics, name) != off:
            raise InputError(f"{where}.{name} acts only with the robust law (law.type: robust); "
                             f"this run has law.type: {law_type}")


def check_tick_grid(where, period, jitter, grid):
    """With jitter, the ticks fall on a grid finer than the jitter (``grid``
    0: period / 40; with two rates the adaptation period, passed as ``grid``)."""
    grid = grid or period / 40.0
    if jitter and grid > period * jitter:
        raise InputError(f"{where}.grid ({grid:g} s) must be finer than the jitter "
                         f"({where}.jitter x {where}.period = {period * jitter:g} s)")


def check_observer_gains(where, beta, gamma):
    """Theorem 2 needs beta > 4 gamma / 9 (eq. 30)."""
    if not beta > 4.0 * gamma / 9.0:
        raise InputError(f"{where}.beta: Theorem 2 needs beta > 4 gamma / 9 (eq. 30) = {4 * gamma / 9:.4g}, "
                         f"got beta = {beta:g} with gamma = {gamma:g}")


def check_run_choices(controller, task_feedback, kinematic_baseline, baseline_q_r, vendor):
    """The relations between a run's choices: the measured task feedback replaces an observer, the
    q_r of eq. (45) is a PID position vendor's."""
    if task_feedback == "measured" and controller == "filter_regulation":
        raise InputError("task_feedback: 'measured' replaces the observer (observer_tracking, observer_regulation)")
    if kinematic_baseline and baseline_q_r == "eq45" and vendor != "pid_position":
        raise InputError("baseline_q_r: 'eq45' (the q_r of Sec. III-D) needs a pid_position vendor")


def check_kinematics(kinematics, n, model="the robot"):
    """``kinematics: arm3`` is the paper's 3-DOF arm with tool (a_k = [l2,
    l3, lE] estimated): a robot of 3 driven joints."""
    if kinematics == "arm3" and n != 3:
        raise InputError(f"kinematics: 'arm3' is the paper's 3-DOF arm with tool (a_k = [l2, l3, lE]); "
                         f"{model} drives {n} joints: give kinematics: known (x and J of robot.task_frame "
                         "from the model)")


SINUSOID_RULES = Rules("Sinusoid", {
    "bias": numbers_of(optional=True), "amplitude": numbers_of(optional=True),
    "omega": number(**NON_NEGATIVE), "phase": numbers_of(optional=True), "degrees": flag(),
})


def check_sinusoid(where, sinusoid, size=None):
    """A desired ``Sinusoid``: finite numbers, omega >= 0, and bias,
    amplitude and phase each empty or of one length (``size`` if given: at
    least one of them has it)."""
    check_fields(where, sinusoid, SINUSOID_RULES)
    given = {name: len(getattr(sinusoid, name)) for name in ("bias", "amplitude", "phase")
             if len(getattr(sinusoid, name))}
    want = size if size is not None else max(given.values(), default=0)
    for name, length in given.items():
        if length != want:
            raise InputError(f"{where}.{name} must be {want} finite numbers, got {shown(list(getattr(sinusoid, name)))}")
    if size is not None and not given:
        raise InputError(f"{where} must give bias, amplitude or phase ({size} entries each)")
    return sinusoid
