"""Frozen dataclasses from nested mappings (YAML), every key at every level checked.

:func:`merged` applies a mapping onto a dataclass instance: a key the dataclass does not have,
or a value of the wrong type, raises :class:`ConfigError` naming the dotted key
(``eval.every_step``); a mapping under a dataclass-typed field merges into that field's value,
so a partial section keeps the other settings.  :func:`as_dict` is the inverse (JSON / YAML
types: tuples become lists).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from functools import cache
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")


class ConfigError(ValueError):
    """A config key that does not exist or a value of the wrong type."""


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(tp: Any, value: Any, key: str, current: Any = None) -> Any:
    """``value`` as type ``tp`` (``current``: the field's value a mapping merges into)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(tp)
        if value is None and type(None) in options:
            return None
        for option in (o for o in options if o is not type(None)):
            try:
                return _convert(option, value, key, current)
            except ConfigError:
                continue
        raise ConfigError(f"{key}: expected {_type_name(tp)}, got {value!r}")
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key}: expected a mapping, got {value!r}")
        base = current if current is not None else tp()  # type: ignore[operator]  # tp: a class
        return merged(base, value, f"{key}.")
    if origin in (tuple, list):
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        args = typing.get_args(tp)
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            if len(value) != len(args):
                raise ConfigError(f"{key}: expected {len(args)} values, got {value!r}")
            items = [
                _convert(a, v, f"{key}[{i}]")
                for i, (a, v) in enumerate(zip(args, value, strict=True))
            ]
        else:
            items = [_convert(args[0], v, f"{key}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        return float(value)
    if tp in (int, bool, str):
        if not isinstance(value, tp) or (tp is int and isinstance(value, bool)):
            raise ConfigError(f"{key}: expected {tp.__name__}, got {value!r}")
        return value
    raise TypeError(f"{key}: unsupported config type {tp!r}")  # a bug in a config class


def merged(base: T, data: Mapping[str, Any], prefix: str = "") -> T:
    """``base`` with the settings of ``data`` (nested, checked; see the module docstring)."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: expected a mapping, got {data!r}")
    names = {f.name for f in dataclasses.fields(base)}
    unknown = [k for k in data if k not in names]
    if unknown:
        raise ConfigError(
            f"unknown config key {prefix}{unknown[0]}"
            + (f" (and {', '.join(map(str, unknown[1:]))})" if len(unknown) > 1 else "")
            + f"; {prefix.rstrip('.') or 'the top level'} has {', '.join(sorted(names))}"
        )
    hints = _hints(type(base))
    changes = {k: _convert(hints[k], v, f"{prefix}{k}", getattr(base, k)) for k, v in data.items()}
    try:
        return dataclasses.replace(base, **changes)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:  # the dataclass's own checks
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: {exc}") from None


def as_dict(obj: Any) -> Any:
    """A config dataclass as plain dicts, lists and scalars (JSON / YAML safe)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: as_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, list | tuple):
        return [as_dict(v) for v in obj]
    return obj
