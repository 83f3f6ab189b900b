"""Result files: output paths checked before any compute, written atomically, strict JSON.

Every writer of results (benchmark, campaign, validate, bench, damage-map, calibrate, tune, soak)
goes through these: :func:`check_output_path` before the work starts (the parent folder exists and
is writable, the path is not a folder, an existing file is refused unless ``force``), then
:func:`atomic_write_text` / :func:`atomic_write_json` / :func:`atomic_write_csv` (a temporary file
in the same folder, then ``os.replace``: a reader sees the old file or the new one, never half of
one). JSON is strict: NaN and +-inf become ``null`` (``allow_nan=False`` after the conversion).
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from typing import Any, Iterable, Mapping, Sequence


def check_output_path(path, force: bool = False, what: str = "output file") -> str:
    """``path`` if a result can be written there, else ValueError saying why (before any compute)."""
    if path is None or not isinstance(path, (str, os.PathLike)) or not os.fspath(path):
        raise ValueError(f"{what} must be a file path, got {path!r}")
    path = os.fspath(path)
    if os.path.isdir(path):
        raise ValueError(f"{what} {path!r} is a folder; give a file path")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise ValueError(f"{what} {path!r}: the folder {parent!r} does not exist (create it first)")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {path!r}: the folder {parent!r} is not writable")
    if os.path.lexists(path) and not force:
        raise ValueError(f"{what} {path!r} exists; pass --force (force=True) to overwrite it")
    return path


def check_output_dir(path, what: str = "output folder") -> str:
    """``path`` if figures / files can be put there: an existing writable folder, or a new one whose
    nearest existing ancestor is a writable folder."""
    if path is None or not isinstance(path, (str, os.PathLike)) or not os.fspath(path):
        raise ValueError(f"{what} must be a folder path, got {path!r}")
    path = os.fspath(path)
    probe = os.path.abspath(path)
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        raise ValueError(f"{what} {path!r}: {probe!r} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {path!r}: the folder {probe!r} is not writable")
    return path


def strict(x: Any) -> Any:
    """A JSON-plain copy: NaN / +-inf to None, numpy scalars and arrays to Python, tuples to lists."""
    import numpy as np  # here: checking a path must not wait for numpy
    if isinstance(x, Mapping):
        return {str(k): strict(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [strict(v) for v in x]
    if isinstance(x, np.ndarray):
        return [strict(v) for v in x.tolist()]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def atomic_write_text(path, text: str) -> str:
    """Write ``text`` to ``path`` through a temporary file in the same folder and ``os.replace``."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600: give the file the mode open() would
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    return path


def dumps_json(obj: Any, indent: int | None = 2) -> str:
    """Strict JSON text (:func:`strict`, then ``allow_nan=False``)."""
    return json.dumps(strict(obj), indent=indent, allow_nan=False) + "\n"


def atomic_write_json(path, obj: Any, indent: int | None = 2) -> str:
    return atomic_write_text(path, dumps_json(obj, indent))


def atomic_write_csv(path, rows: Sequence[Mapping], fieldnames: Iterable[str] | None = None) -> str:
    """Rows as CSV (header = ``fieldnames`` or the first row's keys), atomically."""
    buf = io.StringIO()
    fields = list(fieldnames) if fieldnames is not None else (list(rows[0]) if rows else [])
    w = csv.DictWriter(buf, fieldnames=fields)
    w.writeheader()
    w.writerows(rows)
    return atomic_write_text(path, buf.getvalue())
