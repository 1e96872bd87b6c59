"""Atomic file writing: a temporary file in the same folder, fsync, then rename.

A reader never sees a half-written file, and a crash in the middle of a write
leaves the previous version in place. Every output of granrheo goes through
these helpers:

* ``write_json(path, obj)``: standard JSON (NaN and infinities become ``null``);
* ``save_npz(path, **arrays)``: ``numpy.savez_compressed``;
* ``atomic_write_bytes(path, data)``: any bytes;
* ``atomic_write_via(path, write)``: a file written by another library that
  wants a file name (``meshio.write``, ``Figure.savefig``);
* ``jsonable(obj)``: the plain-Python value that ``write_json`` would write
  (numpy scalars and arrays as numbers and lists, non-finite floats as None).

Written files get the ordinary mode ``0o666 & ~umask`` (``mkstemp`` alone makes
them 0600). numpy is imported only when an object needs it.
"""

from __future__ import annotations

import io
import json
import math
import os
import tempfile
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _umask()
#: the mode of every file granrheo writes
FILE_MODE = 0o666 & ~_UMASK


def _temp_path(path: Path, suffix: str = "") -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + suffix, dir=path.parent)
    os.close(fd)
    return tmp


def _fsync_file(name: str) -> None:
    fd = os.open(name, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_via(path: str | Path, write) -> Path:
    """Let ``write(tmp_name)`` write a temporary file beside ``path``, then rename it to ``path``.

    For writers that take a file name (``meshio.write``, ``Figure.savefig``). The
    suffix of the temporary name is that of ``path`` so that writers choosing a
    format by extension choose the right one. Nothing is left behind if
    ``write`` raises.
    """
    path = Path(path)
    tmp = _temp_path(path, path.suffix)
    try:
        write(tmp)
        os.chmod(tmp, FILE_MODE)
        _fsync_file(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file + ``os.replace``)."""
    path = Path(path)
    tmp = _temp_path(path)
    try:
        with open(tmp, "wb") as fh:
            os.fchmod(fh.fileno(), FILE_MODE)
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def _json_default(obj):
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _clean(obj):
    """Replace non-finite floats by None (numpy scalars and arrays included) so that the JSON is standard."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if type(obj).__module__ == "numpy" and hasattr(obj, "tolist"):  # numpy scalar or array
        return _clean(obj.tolist())
    return obj


def _dumps(obj, indent=None) -> str:
    return json.dumps(_clean(obj), indent=indent, default=_json_default, allow_nan=False)


def jsonable(obj):
    """``obj`` as ``write_json`` writes it, read back: plain dicts, lists, numbers, strings and None."""
    return json.loads(_dumps(obj))


def write_json(path: str | Path, obj) -> Path:
    """Write ``obj`` as indented standard JSON (NaN/Inf become null), atomically."""
    return atomic_write_bytes(path, (_dumps(obj, indent=2) + "\n").encode())


def save_npz(path: str | Path, **arrays) -> Path:
    """``numpy.savez_compressed`` into ``path``, atomically."""
    import numpy as np

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())
