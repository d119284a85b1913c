"""Input checks shared by every layer, each raising ValueError with the name
of what was given and what is allowed; and DivergedError, what a block
raises when what it reads or holds is no longer a valid number.

Scenario files are checked field by field where they are read
(``harness.scenarios``); the blocks check their own arguments with these
functions, so a block built from Python gets the same messages.
"""
import math
import numbers

import numpy as np


class DivergedError(RuntimeError):
    """Raised inside a simulation when a run has diverged (non-finite values or
    an error beyond the scenario's limit)."""

    def __init__(self, time, reason):
        super().__init__(f"diverged at t = {time:.4f} s: {reason}")
        self.time = time
        self.reason = reason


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
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (n,) or not np.all(np.isfinite(v)):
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
    """None, or a positive limit per joint (a scalar is broadcast)."""
    if value is None:
        return None
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be None or positive numbers, got {value!r}") from err
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have length {n}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or not np.all(arr > 0):
        raise ValueError(f"{name} must have positive finite entries, got {arr}")
    return arr


class InputError(ValueError):
    """A bad value in a file or on the command line: the message is one line
    naming where it is, the field and what is allowed (the command line shows
    it as is and exits with 2)."""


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
        raise InputError(f"{name} must be {what}, got {value!r}")
    return value


def checked_numbers(name, values, *, lengths=None, low=None, high=None, low_open=False, high_open=False):
    """A list of finite numbers in the given range whose length is one of
    ``lengths`` (None: any), else an InputError saying what is allowed."""
    allowed = _range_text(low, high, low_open, high_open)
    what = "finite numbers" if allowed == "finite" else f"finite numbers {allowed}"
    if lengths:
        what = " or ".join(str(k) for k in sorted(set(lengths))) + " " + what
    ok = (isinstance(values, (list, tuple, np.ndarray)) and (not lengths or len(values) in lengths)
          and all(not isinstance(v, bool) and isinstance(v, numbers.Real)
                  and _in_range(float(v), low, high, low_open, high_open) for v in values))
    if not ok:
        raise InputError(f"{name} must be {what}, got {list(values) if isinstance(values, tuple) else values!r}")
    return values


def checked_choice(name, value, choices):
    """One of ``choices``, else an InputError listing them."""
    if value not in choices:
        raise InputError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def checked_multiple(name, value, base, base_name):
    """``value`` a whole multiple (>= 1) of ``base`` (to 1e-6 of a tick), else an InputError."""
    ticks = value / base
    if ticks < 1 - 1e-9 or abs(ticks - round(ticks)) > 1e-6:
        raise InputError(f"{name} must be a whole multiple of {base_name} = {base:g} s, got {value:g} s "
                         f"({ticks:.6g} ticks)")
    return value
