"""Typed, validated YAML configuration for every file the project reads (STYLE.md, practice 7).

`load_yaml(path)` reads a mapping; `build(cls, data, where=...)` turns a mapping into a
frozen dataclass, field by field, with the field types as the schema:

- unknown keys are errors, named with their full path (`guidance.r_mn_m`);
- values must have the field's type (a number for float, true/false for bool, one of the
  names for an Enum, a list for tuples, a mapping for nested dataclasses);
- range checks come from the dataclass's own `__post_init__` (ValueError) and are
  reported with the section's path;
- a field whose metadata says `{FILE_KEY: False}` is not a key of the file (the loader
  derives it from other keys); naming it is an unknown key.

`to_data(obj)` is the inverse: the mapping `build` would turn back into `obj` (enums by
their names, tuples as lists), so a changed value is validated by building the whole tree
again, exactly as the file would be (`companion.run.params`).

Every failure is a `ConfigError` whose message is one line: `FILE: KEY: what was wrong`.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import math
import re
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar, Union

import yaml

from companion.errors import ConfigError

T = TypeVar("T")

#: Field metadata key: False for a field the file does not set (module docstring).
FILE_KEY = "file_key"


class DuplicateKeyError(yaml.MarkedYAMLError):
    """A mapping names the same key twice (YAML says keys are unique; PyYAML keeps the last)."""


class UniqueKeyLoader(yaml.SafeLoader):
    """`yaml.SafeLoader` that refuses a key given twice in one mapping, naming it and its line,
    and reads `1e-3` as a number (YAML 1.2; PyYAML's YAML 1.1 makes it the string '1e-3')."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            try:
                first = seen.get(key)
            except TypeError:  # an unhashable key: SafeLoader reports it below
                continue
            if first is not None:
                raise DuplicateKeyError(
                    problem=f"duplicate key {key!r} (first given at line {first})",
                    problem_mark=key_node.start_mark,
                )
            seen[key] = line
        return super().construct_mapping(node, deep=deep)


UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping; any problem is a one-line ConfigError naming the file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: file not found") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a UTF-8 text file") from None
    try:
        data = yaml.load(text, Loader=UniqueKeyLoader)  # a SafeLoader
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ConfigError(f"{p}: invalid YAML{where}: {problem}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: expected a mapping of keys at the top level")
    return data


def _describe(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _convert(tp: Any, value: Any, key: str, source: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (Union, types.UnionType):
        non_none = [a for a in args if a is not type(None)]
        if value is None and type(None) in args:
            return None
        if len(non_none) == 1:
            return _convert(non_none[0], value, key, source)
        raise TypeError(f"unsupported type {tp}")  # pragma: no cover (schema error)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{source}: {key}: expected a number, got {_describe(value)}")
        if not math.isfinite(value):
            raise ConfigError(f"{source}: {key}: expected a finite number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{source}: {key}: expected an integer, got {_describe(value)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: {key}: expected true or false, got {_describe(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{source}: {key}: expected a string, got {_describe(value)}")
        return value
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        names = [m.value for m in tp]
        if value not in names:
            raise ConfigError(
                f"{source}: {key}: expected one of {', '.join(map(str, names))}, "
                f"got {_describe(value)}"
            )
        return tp(value)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{source}: {key}: expected a list, got {_describe(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key}[{i}]", source) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(
                f"{source}: {key}: expected a list of {len(args)} values, got {len(value)}"
            )
        return tuple(
            _convert(a, v, f"{key}[{i}]", source) for i, (a, v) in enumerate(zip(args, value))
        )
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return build(tp, value, where=key, source=source)
    raise TypeError(f"unsupported type {tp}")  # pragma: no cover (schema error)


def build(cls: type[T], data: Any, *, where: str, source: str) -> T:
    """Build dataclass `cls` from mapping `data` (see the module docstring)."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: {where}: expected a mapping, got {_describe(data)}")
    hints = typing.get_type_hints(cls)
    fields = {
        f.name: f
        for f in dataclasses.fields(cls)  # type: ignore[arg-type]
        if f.init and f.metadata.get(FILE_KEY, True)
    }
    prefix = f"{where}." if where else ""
    unknown = [k for k in data if k not in fields]
    if unknown:
        raise ConfigError(
            f"{source}: {prefix}{unknown[0]}: unknown key (expected one of "
            f"{', '.join(sorted(fields))})"
        )
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        kwargs[name] = _convert(hints[name], value, f"{prefix}{name}", source)
    missing = [
        n
        for n, f in fields.items()
        if n not in kwargs
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise ConfigError(f"{source}: {prefix}{missing[0]}: missing required key")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{source}: {where or 'top level'}: {exc}") from None


def to_data(obj: Any) -> Any:
    """The YAML data of a value `build` made: dataclasses as mappings of their file keys
    (init fields not marked `{FILE_KEY: False}`), enums as their names, tuples as lists;
    `build(type(obj), to_data(obj), ...) == obj` for a value without such fields."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            f.name: to_data(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if f.init and f.metadata.get(FILE_KEY, True)
        }
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, tuple | list):
        return [to_data(v) for v in obj]
    return obj


def signing_key_from_text(text: str) -> bytes:
    """A MAVLink 2 signing key from an option: 64 hex digits, or a passphrase hashed with
    SHA-256 (as MAVProxy's `signing setup` takes it). Used by both processes' CLIs."""
    stripped = text.strip()
    if len(stripped) == 64:
        try:
            return bytes.fromhex(stripped)
        except ValueError:
            pass
    if not stripped:
        raise ConfigError("--signing-key: empty key")
    return hashlib.sha256(stripped.encode("utf-8")).digest()
