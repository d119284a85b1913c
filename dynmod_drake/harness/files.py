"""Files written whole: each under a temporary name first and renamed over
its place last, so a file is the old one or the new one, never half of one
(also when the command is killed); a write that fails names its file."""
import contextlib
import csv
import io
import json
import os
from pathlib import Path

import numpy as np


@contextlib.contextmanager
def naming(path):
    """Re-raise an OSError without a file name (a failed write: a full disk,
    a file size limit) as one naming ``path``."""
    try:
        yield
    except OSError as e:
        if e.filename is not None:
            raise
        raise OSError(e.errno, e.strerror or str(e), str(path)) from None


def write_text(path, text):
    """Write ``text`` to ``path`` whole (a temporary file in the same folder,
    then renamed); an OSError names ``path``."""
    _write_whole(path, lambda tmp: tmp.write_text(text))


def write_bytes(path, data):
    """Write ``data`` to ``path`` whole, as :func:`write_text` does."""
    _write_whole(path, lambda tmp: tmp.write_bytes(data))


def write_figure(path, fig, **options):
    """Save the matplotlib figure ``fig`` to ``path`` whole (``options``: of
    ``savefig``; the format from the suffix of ``path``)."""
    path = Path(path)
    # matplotlib's tick placement overflows on the signals of a run that diverged far (errors of
    # 1e306): the figure is drawn all the same, and numpy's warning would be a line of the command
    # that says nothing of the run
    with np.errstate(over="ignore", invalid="ignore"):
        _write_whole(path, lambda tmp: fig.savefig(tmp, format=path.suffix.lstrip(".") or None, **options))


def _write_whole(path, write):
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise OSError(e.errno, e.strerror or str(e), str(path)) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_json(path, data, **options):
    """:func:`write_text` of ``data`` as JSON (``options``: of ``json.dumps``)."""
    write_text(path, json.dumps(data, **options))


def csv_text(fields, rows):
    """``rows`` (dicts) as CSV text with the header ``fields`` (for :func:`write_text`)."""
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=fields)
    writer.writeheader()
    writer.writerows(rows)
    return text.getvalue()
