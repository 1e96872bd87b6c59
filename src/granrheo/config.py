"""TOML files -> validated frozen dataclasses, with errors that name the key.

One mechanism serves scenes (``granrheo.dem.scene``), continuum cases
(``granrheo.continuum``) and command-line overrides:

* a section is a frozen dataclass whose fields carry metadata made by
  :func:`param` (documentation, allowed range or choices);
* :func:`from_table` builds a section from a TOML table, refusing unknown
  keys, wrong types and out-of-range values with a :class:`ConfigError`
  whose one-line message names the file, the dotted key and what is allowed;
* :func:`apply_overrides` applies ``--set KEY=VALUE`` strings (dotted keys,
  TOML-syntax values) to a nested dict before it is validated.

Example::

    @dataclass(frozen=True)
    class Material:
        e: float = param(0.1, "normal restitution", lo=0.0, hi=1.0, lo_open=True)
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A user error in a file or an option: one line, naming the key."""


def param(default, doc: str, *, lo=None, hi=None, lo_open=False, hi_open=False,
          choices=None, unit: str = ""):
    """A dataclass field with documentation and an allowed range.

    ``lo``/``hi`` bound numbers (closed unless ``lo_open``/``hi_open``);
    ``choices`` lists the allowed values of a string.
    """
    meta = dict(doc=doc, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open,
                choices=tuple(choices) if choices else None, unit=unit)
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _type_name(tp) -> str:
    return getattr(tp, "__name__", str(tp))


def show(value, limit: int = 60) -> str:
    """A short one-line description of a user value for an error message.

    Tables and lists are named rather than printed in full, long strings are
    cut, and the repr never spans lines (nor fails on a huge integer).
    """
    if isinstance(value, dict):
        return "a table" if value else "an empty table"
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if value != value else ("inf" if value > 0 else "-inf")
    if isinstance(value, (list, tuple)) and len(str(value)) > limit:
        return f"a list of {len(value)} values"
    try:
        text = repr(value)
    except ValueError:  # an integer beyond Python's str conversion limit
        return "an integer with thousands of digits"
    text = " ".join(text.split())
    if len(text) > limit:
        text = text[: limit - 3] + "..."
    return text


def key_text(name) -> str:
    """A key as written in a message: plain if it is a simple word, else quoted and cut."""
    if isinstance(name, str) and name and len(name) <= 40 and all(
            c.isprintable() and not c.isspace() for c in name):
        return name
    return show(name, 40)


def did_you_mean(name, known, prefix: str = "") -> str:
    """``" (did you mean material.kappa?)"`` when ``name`` is close to one of ``known``, else ``""``."""
    import difflib

    if not isinstance(name, str):
        return ""
    close = difflib.get_close_matches(name, [str(k) for k in known], n=1, cutoff=0.6)
    if not close:
        close = [k for k in map(str, known) if k.lower() == name.lower()]
    return f" (did you mean {prefix}{close[0]}?)" if close else ""


def _coerce(value, tp, key: str, where: str):
    """Check ``value`` against the annotation ``tp``; ints are accepted for floats."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is typing.Union or (origin is not None and str(origin) == "<class 'types.UnionType'>"):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        last = None
        for a in inner:
            try:
                return _coerce(value, a, key, where)
            except ConfigError as exc:  # try the next member
                last = exc
        raise last  # type: ignore[misc]
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}{key}: expected a list, got {show(value)}")
        elem = args[0] if args else Any
        return tuple(_coerce(v, elem, f"{key}[{i}]", where) for i, v in enumerate(value))
    if tp is Any:
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}{key}: expected a number, got {show(value)}")
        try:
            value = float(value)
        except OverflowError:
            raise ConfigError(f"{where}{key}: must be finite, got {show(value)}") from None
        if not math.isfinite(value):
            raise ConfigError(f"{where}{key}: must be finite, got {show(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{where}{key}: expected an integer, got {show(value)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}{key}: expected true or false, got {show(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}{key}: expected a string, got {show(value)}")
        return value
    return value


def _num(x) -> str:
    """A bound as the user would write it: ``0``, ``1``, ``0.2``, ``1e+04``."""
    if isinstance(x, float) and x.is_integer() and abs(x) < 1e6:
        return str(int(x))
    return f"{x:g}" if isinstance(x, float) else str(x)


def range_text(meta) -> str:
    """``(0, 1]``-style text of a field's allowed range."""
    lo, hi = meta.get("lo"), meta.get("hi")
    left = "(" if meta.get("lo_open") or lo is None else "["
    right = ")" if meta.get("hi_open") or hi is None else "]"
    return f"{left}{'-inf' if lo is None else _num(lo)}, {'inf' if hi is None else _num(hi)}{right}"


def outside_range(x, meta) -> bool:
    """True when the number ``x`` is outside the range ``lo``/``hi`` (``lo_open``/``hi_open``) of a :func:`param`."""
    lo, hi = meta.get("lo"), meta.get("hi")
    return ((lo is not None and (x < lo or (bool(meta.get("lo_open")) and x == lo)))
            or (hi is not None and (x > hi or (bool(meta.get("hi_open")) and x == hi))))


def _check_range(value, meta, key: str, where: str):
    if value is None:
        return
    vals = value if isinstance(value, tuple) else (value,)
    for v in vals:
        if meta.get("choices") and v not in meta["choices"]:
            allowed = ", ".join(repr(c) for c in meta["choices"])
            hint = did_you_mean(v, meta["choices"]) if isinstance(v, str) else ""
            raise ConfigError(f"{where}{key} = {show(v)} is not allowed; choose one of {allowed}{hint}")
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            continue
        lo, hi = meta.get("lo"), meta.get("hi")
        bad = False
        if lo is not None and (v < lo or (meta.get("lo_open") and v == lo)):
            bad = True
        if hi is not None and (v > hi or (meta.get("hi_open") and v == hi)):
            bad = True
        if bad:
            raise ConfigError(f"{where}{key} = {show(v)} is out of range {range_text(meta)}")


def from_table(cls, table: dict | None, *, section: str = "", source: str = ""):
    """Build the frozen dataclass ``cls`` from a TOML table, validating every key.

    ``section`` is the dotted prefix used in messages (``"material"``), and
    ``source`` the file name. Nested dataclass fields are built recursively
    from sub-tables.
    """
    where = f"{source}: " if source else ""
    prefix = f"{section}." if section else ""
    if table is None:
        table = {}
    if not isinstance(table, dict):
        what = f"[{section}]" if section else "the file"
        raise ConfigError(f"{where}{what} must be a table, got {show(table)}")
    table = dict(table)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields), key=str)
    if unknown:
        name = unknown[0]
        if isinstance(table[name], dict):
            head = f"unknown table [{prefix}{key_text(name)}]"
        else:
            head = f"unknown key {prefix}{key_text(name)}"
        known = ", ".join(sorted(fields))
        raise ConfigError(f"{where}{head}{did_you_mean(name, fields, prefix)} (known keys in "
                          f"[{section or 'top'}]: {known})")
    kwargs = {}
    for name, f in fields.items():
        tp = hints[name]
        key = prefix + name
        if dataclasses.is_dataclass(tp):
            sub = table.get(name, {})
            if not isinstance(sub, dict):
                raise ConfigError(f"{where}{key} must be a table ([{key}] with keys), got {show(sub)}")
            kwargs[name] = from_table(tp, sub, section=key, source=source)
            continue
        if name not in table:
            continue
        value = _coerce(table[name], tp, key, where)
        _check_range(value, f.metadata, key, where)
        kwargs[name] = value
    obj = cls(**kwargs)
    check = getattr(obj, "validate", None)
    if callable(check):
        try:
            check()
        except ConfigError as exc:
            raise ConfigError(f"{where}{exc}") from None
    return obj


def to_table(obj) -> dict:
    """The inverse of :func:`from_table`: a nested dict of plain values (tuples as lists)."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            out[f.name] = to_table(v)
        elif isinstance(v, tuple):
            out[f.name] = list(v)
        elif v is not None:
            out[f.name] = v
    return out


def describe(cls, section: str = "") -> list[tuple[str, str, Any, str]]:
    """(dotted key, type, default, doc with range) for every key: used by docs and --help."""
    rows = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{section}.{f.name}" if section else f.name
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            rows.extend(describe(tp, key))
            continue
        m = f.metadata
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        doc = m.get("doc", "")
        if m.get("choices"):
            doc += " (one of " + ", ".join(map(repr, m["choices"])) + ")"
        elif m.get("lo") is not None or m.get("hi") is not None:
            left = "(" if m.get("lo_open") else "["
            right = ")" if m.get("hi_open") else "]"
            lo = "-inf" if m.get("lo") is None else m["lo"]
            hi = "inf" if m.get("hi") is None else m["hi"]
            doc += f" {left}{lo}, {hi}{right}"
        rows.append((key, _type_name(tp), default, doc))
    return rows


def load_toml(path: str | Path) -> dict:
    """Read a TOML file; a missing file or a syntax error is a ConfigError."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder, expected a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({_first_line(exc)})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file (not UTF-8)") from None
    except ValueError as exc:  # e.g. an integer with more digits than Python converts
        raise ConfigError(f"{path}: not valid TOML ({_first_line(exc)})") from None
    except RecursionError:
        raise ConfigError(f"{path}: not valid TOML (nested too deeply)") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror or exc})") from None


def _first_line(exc) -> str:
    lines = str(exc).splitlines()
    return lines[0] if lines else type(exc).__name__


def load_json(path: str | Path, hint: str = ""):
    """Read a JSON file; a missing file or a syntax error is a one-line ConfigError."""
    import json

    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file{hint}") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: is a folder, expected a JSON file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid JSON ({_first_line(exc)})") from None
    except RecursionError:
        raise ConfigError(f"{path}: not valid JSON (nested too deeply)") from None
    except ValueError as exc:  # e.g. an integer with more digits than Python converts
        raise ConfigError(f"{path}: not valid JSON ({_first_line(exc)})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror or exc})") from None


def parse_value(text: str):
    """A ``--set`` value in TOML syntax (``0.05``, ``true``, ``"abc"``, ``[1, 2]``); bare words are strings."""
    if "\n" in text or "\r" in text:
        raise ConfigError(f"--set value {show(text)}: must be on one line")
    try:
        parsed = tomllib.loads(f"v = {text}")
    except (tomllib.TOMLDecodeError, RecursionError):
        return text
    except ValueError:  # an integer beyond Python's conversion limit
        raise ConfigError(f"--set value {show(text)}: not a usable number") from None
    return parsed["v"] if set(parsed) == {"v"} else text


def apply_overrides(table: dict, overrides: list[str] | tuple[str, ...] | None) -> dict:
    """Apply ``KEY=VALUE`` strings with dotted keys to a nested dict (returns a new dict)."""
    import copy

    out = copy.deepcopy(table)
    for item in overrides or ():
        if not isinstance(item, str):
            raise ConfigError(f"--set {show(item)}: expected a KEY=VALUE string")
        if "=" not in item:
            raise ConfigError(f"--set {show(item)}: expected KEY=VALUE, e.g. --set drive.I=0.05")
        key, text = item.split("=", 1)
        key = key.strip()
        parts = [p.strip() for p in key.split(".")]
        if not all(parts) or any(c.isspace() or not c.isprintable() for c in "".join(parts)):
            raise ConfigError(f"--set {show(item)}: malformed key {show(key)} (expected e.g. drive.I)")
        key = ".".join(parts)
        node = out
        for i, p in enumerate(parts[:-1]):
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"--set {key}: {'.'.join(parts[:i + 1])} is a value, not a table")
            node = nxt
        node[parts[-1]] = parse_value(text.strip())
    return out


def first_difference(a, b, prefix=""):
    """(dotted key, value in a, value in b) of the first difference of two nested tables, or None."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if a.get(k) != b.get(k):
                return first_difference(a.get(k), b.get(k), f"{prefix}{k}.")
        return None
    if a == b:
        return None
    return prefix.rstrip(".") or "(top)", a, b
