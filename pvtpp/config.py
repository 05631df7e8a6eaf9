"""YAML -> dataclass configuration, with unknown and mistyped keys rejected.

Every component owns a dataclass config; this module turns YAML (or a dict) into it, checking each
key against the dataclass fields and each value against the field's type, and applies
``--set a.b=c`` overrides. There is no global config object.

Errors are :class:`ConfigError` and name the file and the dotted key, e.g.::

    missions/follow.yaml: key 'control.standof_m': unknown key (known: altitude_m, standoff_m)
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin

import yaml

from pvtpp.compat import UNION_TYPES, get_type_hints

__all__ = [
    "ConfigError",
    "apply_overrides",
    "from_dict",
    "load_config",
    "parse_override",
    "safe_yaml",
    "short_repr",
    "to_dict",
]

T = TypeVar("T")

#: how much of a bad value an error message quotes
_REPR_CHARS = 80


def short_repr(value: Any, limit: int = _REPR_CHARS) -> str:
    """``repr(value)`` cut to ``limit`` characters, so that an error message stays one readable line.

    Containers are not expanded past the limit (a hostile file cannot make a message large).
    """
    if isinstance(value, (list, tuple, dict, set, frozenset)) and len(value) > limit:
        return f"<{type(value).__name__} of {len(value)} items>"
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 3]}..."


class _NoAliasLoader(yaml.SafeLoader):
    """A safe loader that refuses anchors and aliases: configs never need them, and an alias
    chain of a few hundred bytes expands to gigabytes (the "billion laughs")."""

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent):
            what = "aliases (*name)"
        elif getattr(event, "anchor", None) is not None:
            what = "anchors (&name)"
        else:
            return super().compose_node(parent, index)
        raise yaml.composer.ComposerError(
            None, None, f"{what} are not allowed in configuration files", event.start_mark
        )


def safe_yaml(text: str, source: str) -> Any:
    """Parse YAML (or JSON) text from ``source`` with the safe loader, anchors and aliases refused.

    Raises :class:`ConfigError` naming the source and the line for anything that is not valid.
    """
    try:
        return yaml.load(text, Loader=_NoAliasLoader)
    except yaml.YAMLError as exc:
        raise ConfigError(source, "", f"not valid YAML: {_one_line(exc)}") from None
    except RecursionError:
        raise ConfigError(source, "", "not valid YAML: nested too deeply") from None


def _one_line(exc: yaml.YAMLError) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= 300 else f"{text[:297]}..."


class ConfigError(ValueError):
    """A configuration problem, naming the source (file) and the dotted key."""

    def __init__(self, source: str, key: str, problem: str) -> None:
        self.source = source
        self.key = key
        self.problem = problem
        where = f"key '{key if len(key) <= 120 else key[:117] + '...'}'" if key else "top level"
        super().__init__(f"{source}: {where}: {problem}")


#: the words YAML 1.1 (PyYAML's loader) turns into booleans: a Literal choice spelt so (``off``,
#: ``on``, ``yes``, ``no``) arrives as a bool and is taken back as that word
_YAML_BOOL_WORDS = {False: ("off", "no", "false"), True: ("on", "yes", "true")}


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _convert(tp: Any, value: Any, source: str, key: str) -> Any:
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in UNION_TYPES:
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, source, key)
            except ConfigError as exc:
                errors.append(exc.problem)
        raise ConfigError(
            source, key, f"expected {_type_name(tp)}, got {short_repr(value)} ({'; '.join(errors)})"
        )
    if origin is Literal:
        allowed = get_args(tp)
        if isinstance(value, bool):  # a choice YAML 1.1 reads as a boolean (input_filter: off)
            words = [w for w in _YAML_BOOL_WORDS[value] if w in allowed]
            if len(words) == 1:
                value = words[0]
        if value not in allowed:
            raise ConfigError(
                source, key, f"must be one of {', '.join(map(repr, allowed))}, got {short_repr(value)}"
            )
        return value
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, Mapping):
            raise ConfigError(source, key, f"expected a mapping for {tp.__name__}, got {short_repr(value)}")
        return from_dict(tp, value, source=source, prefix=key)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            allowed = ", ".join(repr(m.value) for m in tp)
            raise ConfigError(source, key, f"must be one of {allowed}, got {short_repr(value)}") from None
    if origin in (list, tuple, set, frozenset) or tp in (list, tuple):
        if isinstance(value, (str, bytes)) or not isinstance(value, Iterable) or isinstance(value, Mapping):
            raise ConfigError(source, key, f"expected a list, got {short_repr(value)}")
        items = list(value)
        args = get_args(tp)
        if origin is tuple and args and not (len(args) == 2 and args[1] is Ellipsis):
            if len(items) != len(args):
                raise ConfigError(source, key, f"expected {len(args)} items, got {len(items)}")
            return tuple(_convert(a, v, source, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, items)))
        item_tp = args[0] if args else Any
        conv = [_convert(item_tp, v, source, f"{key}[{i}]") for i, v in enumerate(items)]
        return (origin or tp)(conv) if (origin or tp) is not list else conv
    if origin is dict or tp is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(source, key, f"expected a mapping, got {short_repr(value)}")
        args = get_args(tp) or (Any, Any)
        return {
            _convert(args[0], k, source, _join(key, str(k))): _convert(args[1], v, source, _join(key, str(k)))
            for k, v in value.items()
        }
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(source, key, f"expected true or false, got {short_repr(value)}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ConfigError(source, key, f"expected an integer, got {short_repr(value)}")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            v = float(value)
            if math.isnan(v):
                raise ConfigError(source, key, "NaN is not allowed")
            return v
        if isinstance(value, str) and value.strip().lower() in ("inf", "+inf", ".inf", "-inf", "-.inf"):
            return float(value.replace(".", ""))
        raise ConfigError(source, key, f"expected a number, got {short_repr(value)}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(source, key, f"expected a string, got {short_repr(value)}")
    if tp is Path:
        if isinstance(value, (str, Path)):
            return Path(value)
        raise ConfigError(source, key, f"expected a path, got {short_repr(value)}")
    raise ConfigError(source, key, f"unsupported field type {_type_name(tp)}")


def from_dict(cls: type[T], data: Mapping[str, Any], source: str = "<dict>", prefix: str = "") -> T:
    """Build dataclass ``cls`` from ``data``, rejecting unknown keys and wrong types."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    if not isinstance(data, Mapping):
        raise ConfigError(source, prefix, f"expected a mapping, got {type(data).__name__}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = [k for k in data if k not in fields]
    if unknown:
        raise ConfigError(
            source, _join(prefix, str(unknown[0])), f"unknown key (known: {', '.join(sorted(fields))})"
        )
    kwargs = {}
    for name, value in data.items():
        kwargs[name] = _convert(hints[name], value, source, _join(prefix, name))
    missing = [
        n
        for n, f in fields.items()
        if n not in kwargs and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING  # type: ignore[misc]
    ]
    if missing:
        raise ConfigError(source, _join(prefix, missing[0]), "required key is missing")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:  # __post_init__ validation
        raise ConfigError(source, prefix, str(exc)) from exc


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"a.b=c"`` -> (["a", "b"], value) with the value parsed as a YAML scalar or flow list."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError("--set", text, "an override must look like a.b=value")
    try:
        value = safe_yaml(raw, "--set") if raw.strip() else ""
    except ConfigError as exc:
        raise ConfigError("--set", key, f"cannot parse value {short_repr(raw)}: {exc.problem}") from None
    return key.strip().split("."), value


def apply_overrides(data: dict[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """Apply ``a.b=c`` overrides to a nested dict (returns a new dict)."""
    import copy

    out = copy.deepcopy(data)
    for text in overrides:
        path, value = parse_override(text)
        node = out
        for part in path[:-1]:
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            elif not isinstance(nxt, dict):
                raise ConfigError("--set", text.partition("=")[0], f"'{part}' is not a mapping")
            node = nxt
        node[path[-1]] = value
    return out


def load_config(cls: type[T], path: str | Path | None = None, overrides: Iterable[str] = ()) -> T:
    """Load ``cls`` from a YAML file (or from defaults if ``path`` is None) plus overrides."""
    data: dict[str, Any] = {}
    source = "<defaults>"
    if path is not None:
        source = str(path)
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ConfigError(source, "", f"cannot read file: {exc.strerror}") from exc
        loaded = safe_yaml(text, source)
        if loaded is None:
            loaded = {}
        if not isinstance(loaded, dict):
            raise ConfigError(source, "", f"expected a mapping at the top, got {type(loaded).__name__}")
        data = loaded
    overrides = list(overrides)
    if overrides:
        data = apply_overrides(data, overrides)
        source = f"{source} (with --set {', '.join(overrides)})"
    return from_dict(cls, data, source=source)


def to_dict(obj: Any) -> Any:
    """A dataclass config back to plain YAML-able data (enums by value, paths as strings)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj
