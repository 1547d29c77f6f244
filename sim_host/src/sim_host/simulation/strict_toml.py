"""Strict TOML into frozen dataclasses: unknown fields, wrong types and out-of-range values fail.

A dataclass describes one TOML table. Each field's type hint says what TOML value it takes
(``float``, ``int``, ``str``, ``bool``, a ``Literal`` of strings, a fixed-length
``tuple[float, float]``, a variable-length ``tuple[float, ...]``, a nested dataclass for a
sub-table, a ``tuple[SomeDataclass, ...]`` for an array of tables, or ``X | None``), and its
metadata may carry an allowed range (:func:`bounded`). A field without a default is required.
A dataclass may define ``check(self) -> list[tuple[str, str]]`` for rules that span fields;
it returns (field, message) pairs. Every error becomes one :class:`ConfigError` naming the file,
the dotted field path and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

T = TypeVar("T")


class ConfigError(Exception):
    """A config file that cannot be used: names the file, the field and what is allowed."""

    def __init__(self, file: str | Path, field: str, message: str) -> None:
        self.file = str(file)
        self.field = field
        self.message = message
        where = f"{self.file}: {field}" if field else self.file
        super().__init__(f"{where}: {message}")


@dataclasses.dataclass(frozen=True)
class Range:
    """An allowed closed or half-open interval, with the unit for messages."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""

    def contains(self, v: float) -> bool:
        if self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo):
            return False
        return not (self.hi is not None and (v >= self.hi if self.hi_open else v > self.hi))

    def describe(self) -> str:
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        left = "(" if self.lo_open or self.lo is None else "["
        right = ")" if self.hi_open or self.hi is None else "]"
        unit = f" {self.unit}" if self.unit else ""
        return f"{left}{lo}, {hi}{right}{unit}"


def bounded(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
    default: Any = dataclasses.MISSING,
    doc: str = "",
) -> Any:
    """A dataclass field whose numeric value (or every element of it) must lie in a range."""
    meta = {"range": Range(lo, hi, lo_open, hi_open, unit), "doc": doc}
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def load_toml(path: Path, cls: type[T]) -> T:
    """Read ``path`` and parse it into ``cls``; every failure is a ConfigError naming the file."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(path, "", "file not found") from None
    except OSError as e:
        raise ConfigError(path, "", f"cannot read: {e.strerror}") from None
    try:
        table = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise ConfigError(path, "", f"not UTF-8 text: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(path, "", f"not valid TOML: {e}") from None
    return parse(table, cls, path)


def parse(table: dict[str, Any], cls: type[T], file: str | Path, path: str = "") -> T:
    """Parse a TOML table (already decoded) into the dataclass ``cls``."""
    return _parse_table(table, cls, str(file), path)


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _type_word(v: Any) -> str:
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, int):
        return "an integer"
    if isinstance(v, float):
        return "a float"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return "an array"
    if isinstance(v, dict):
        return "a table"
    return type(v).__name__


def _parse_table(table: Any, cls: type, file: str, path: str) -> Any:
    if not isinstance(table, dict):
        raise ConfigError(file, path, f"expected a table, got {_type_word(table)}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(fields))
    if unknown:
        allowed = ", ".join(fields)
        raise ConfigError(file, _join(path, unknown[0]), f"unknown field (allowed here: {allowed})")
    values: dict[str, Any] = {}
    for name, f in fields.items():
        fpath = _join(path, name)
        if name not in table:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(file, fpath, "missing required field")
            continue
        values[name] = _parse_value(table[name], hints[name], f.metadata, file, fpath)
    obj = cls(**values)
    check = getattr(obj, "check", None)
    if check is not None:
        for sub, message in check():
            raise ConfigError(file, _join(path, sub), message)
    return obj


def _parse_value(v: Any, hint: Any, meta: Any, file: str, path: str) -> Any:
    origin = get_origin(hint)
    args = get_args(hint)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        if v is None:
            return None
        return _parse_value(v, inner[0], meta, file, path)
    if dataclasses.is_dataclass(hint):
        return _parse_table(v, hint, file, path)
    if origin is Literal:
        if not isinstance(v, str) or v not in args:
            allowed = " | ".join(f'"{a}"' for a in args)
            raise ConfigError(file, path, f"expected one of {allowed}, got {v!r}")
        return v
    if origin is tuple:
        if not isinstance(v, list):
            raise ConfigError(file, path, f"expected an array, got {_type_word(v)}")
        if len(args) == 2 and args[1] is Ellipsis:
            elem_hints = [args[0]] * len(v)
        else:
            if len(v) != len(args):
                raise ConfigError(
                    file, path, f"expected an array of {len(args)} values, got {len(v)}"
                )
            elem_hints = list(args)
        return tuple(
            _parse_value(x, h, meta, file, f"{path}[{i}]")
            for i, (x, h) in enumerate(zip(v, elem_hints, strict=True))
        )
    if hint is float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(file, path, f"expected a number, got {_type_word(v)}")
        v = float(v)
        if not math.isfinite(v):
            raise ConfigError(file, path, f"expected a finite number, got {v}")
        _check_range(v, meta, file, path)
        return v
    if hint is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(file, path, f"expected an integer, got {_type_word(v)}")
        _check_range(v, meta, file, path)
        return v
    if hint is bool:
        if not isinstance(v, bool):
            raise ConfigError(file, path, f"expected true or false, got {_type_word(v)}")
        return v
    if hint is str:
        if not isinstance(v, str):
            raise ConfigError(file, path, f"expected a string, got {_type_word(v)}")
        return v
    raise TypeError(f"strict_toml: unsupported field type {hint!r} at {path}")


def _check_range(v: float, meta: Any, file: str, path: str) -> None:
    rng: Range | None = meta.get("range") if meta else None
    if rng is not None and not rng.contains(v):
        raise ConfigError(file, path, f"{v:g} is out of range; allowed {rng.describe()}")
