"""Typed, frozen stage configs loaded from YAML.

Every stage owns one frozen dataclass. :func:`from_mapping` builds it from a plain mapping
(nested dataclasses recurse) and fails with the dotted path of an unknown or missing key,
e.g. ``pipeline.sage.cell_deg: unknown key``. Values are checked against the field's type
(int, float, bool, str, tuple, nested dataclass); ints are accepted where floats are
expected, nothing else is coerced.
"""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
from collections.abc import Mapping
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path, PurePath
from typing import Any, ClassVar, TypeVar

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A config file or mapping does not match its dataclass."""


class Defaults:
    """Mixin of the stage configs: ``Cls.default()`` is the section ``DEFAULTS`` names in a
    YAML file shipped with the package, the one place a default is written (the dataclass
    fields carry none). ``replace`` is :func:`dataclasses.replace` (validated again)."""

    DEFAULTS: ClassVar[tuple[str, str, str]]
    """(package, resource path inside it, dotted section; "" = the whole file)."""

    @classmethod
    def default(cls: type[T]) -> T:
        return _packaged_default(cls)

    def replace(self: T, **changes: Any) -> T:
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]


@functools.cache
def _packaged_default(cls: type[T]) -> T:
    package, resource, section = cls.DEFAULTS  # type: ignore[attr-defined]
    path = packaged(package, *resource.split("/"))
    data = load_yaml(path)
    if section:
        data = section_of(data, section, path)
    return from_mapping(cls, data, ".".join(p for p in (_stem(path), section) if p))


def _check_value(value: Any, tp: Any, path: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: expected a mapping, got {type(value).__name__}")
        return from_mapping(tp, value, path)
    if origin is typing.Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(f"{path}: {value!r} is not one of {list(typing.get_args(tp))}")
        return value
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _check_value(value, arg, path)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{path}: invalid value {value!r}")
    if origin is dict or tp is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: expected a mapping, got {type(value).__name__}")
        return {str(k): v for k, v in value.items()}
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{path}: expected a list, got {type(value).__name__}")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_check_value(v, args[0], f"{path}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(f"{path}: expected {len(args)} items, got {len(value)}")
        return tuple(
            _check_value(v, a, f"{path}[{i}]")
            for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true/false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {value!r}")
        return value
    return value


def from_mapping(cls: type[T], data: Mapping[str, Any], path: str = "") -> T:
    """Build the frozen dataclass ``cls`` from ``data``; every field must be given.

    Args:
        cls: a dataclass type.
        data: mapping of field name to value (nested mappings for nested dataclasses).
        path: dotted prefix used in error messages.

    Raises:
        ConfigError: on an unknown key, a missing key or a value of the wrong type.
    """
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    prefix = f"{path}." if path else ""
    for key in data:
        if key not in fields:
            raise ConfigError(f"{prefix}{key}: unknown key (valid: {', '.join(fields)})")
    missing = [name for name in fields if name not in data]
    if missing:
        raise ConfigError(f"{prefix}{missing[0]}: missing key")
    kwargs = {name: _check_value(data[name], hints[name], f"{prefix}{name}") for name in fields}
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise ConfigError(f"{path or cls.__name__}: {exc}") from exc


def to_mapping(cfg: Any) -> dict[str, Any]:
    """Plain-data form of a config dataclass for writing YAML: dataclasses and mappings
    become dicts, tuples lists, paths strings."""

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, Mapping):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, tuple | list):
            return [conv(x) for x in v]
        if isinstance(v, PurePath):
            return str(v)
        return v

    return conv(cfg)


def packaged(package: str, *parts: str) -> Traversable:
    """A config file or directory shipped inside ``package`` (read through
    ``importlib.resources``, so it works from a wheel as from a checkout), e.g.
    ``packaged("er_core", "configs", "scenarios")``."""
    return resources.files(package).joinpath(*parts)


def _stem(path: Traversable) -> str:
    name = path.name
    return name.rsplit(".", 1)[0] if "." in name else name


def load_yaml(path: str | Path | Traversable) -> dict[str, Any]:
    """Read a YAML mapping, naming the file in any error."""
    path = Path(path) if isinstance(path, str) else path
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config ({exc.strerror})") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: invalid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return data


def section_of(data: Mapping[str, Any], section: str, where: Any) -> Any:
    """The dotted ``section`` (e.g. ``"sage.grid"``) of a mapping read from ``where``."""
    for part in section.split("."):
        if not isinstance(data, Mapping) or part not in data:
            raise ConfigError(f"{where}: {section}: missing section")
        data = data[part]
    return data


def load_section(cls: type[T], path: str | Path | Traversable, section: str) -> T:
    """Load ``section`` (dotted, e.g. ``"sage"``) of a YAML file into ``cls``."""
    path = Path(path) if isinstance(path, str) else path
    data = section_of(load_yaml(path), section, path)
    return from_mapping(cls, data, f"{_stem(path)}.{section}")


def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``over`` merged into ``base``: nested mappings key by key, anything else replaced."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def set_dotted(data: Mapping[str, Any], overrides: Mapping[str, Any], where: str) -> dict:
    """``data`` with each ``"a.b.c": value`` of ``overrides`` set at its dotted path; a path
    that does not exist in ``data`` fails with its name (a misspelt key never passes)."""
    out = merge(data, {})
    for dotted, value in overrides.items():
        node: Any = out
        parts = str(dotted).split(".")
        for i, part in enumerate(parts):
            if not isinstance(node, dict) or part not in node:
                valid = ", ".join(node) if isinstance(node, dict) else "none"
                raise ConfigError(
                    f"{where}.{dotted}: unknown key {'.'.join(parts[: i + 1])!r} (valid: {valid})"
                )
            if i == len(parts) - 1:
                node[part] = value
            else:
                node[part] = dict(node[part]) if isinstance(node[part], Mapping) else node[part]
                node = node[part]
    return out


def resolve_mapping(
    path: str | Path | Traversable,
    kind: str = "scenario",
    directory: Traversable | None = None,
    _depth: int = 0,
) -> dict[str, Any]:
    """A YAML file's mapping with its ``inherit: <name>`` chain merged in (nested mappings
    merge key by key, the child wins). The named base is looked up beside the file first,
    then in ``directory`` (the packaged configs of its kind)."""
    path = Path(path) if isinstance(path, str) else path
    data = load_yaml(path)
    base_name = data.pop("inherit", None)
    if base_name is None:
        return data
    if _depth > 8:
        raise ConfigError(f"{path}: inherit chain too deep")
    if not isinstance(base_name, str):
        raise ConfigError(f"{path}: inherit: expected a {kind} name, got {base_name!r}")
    places = [p for p in (_parent(path), directory) if p is not None]
    for place in places:
        base_path = place / f"{base_name}.yaml"
        if base_path.is_file():
            return merge(resolve_mapping(base_path, kind, directory, _depth + 1), data)
    where = " or ".join(str(p) for p in places)
    raise ConfigError(f"{path}: inherit: no {kind} {base_name!r} in {where}")


def _parent(path: Traversable) -> Traversable | None:
    return path.parent if isinstance(path, Path) else None


def known_names(directory: Traversable) -> list[str]:
    """The names of the YAML files in ``directory``, sorted."""
    return sorted(_stem(p) for p in directory.iterdir() if p.name.endswith(".yaml"))


def load_named(cls: type[T], path_or_name: str | Path, directory: Traversable, kind: str) -> T:
    """Load ``cls`` from a YAML path, or from ``<directory>/<name>.yaml``, ``inherit``
    resolved; an unknown name lists the known ones."""
    path: Traversable = Path(path_or_name)
    if Path(path_or_name).suffix not in (".yaml", ".yml"):
        path = directory / f"{path_or_name}.yaml"
    if not path.is_file():
        raise ConfigError(f"{path}: no such {kind} (known: {', '.join(known_names(directory))})")
    return from_mapping(cls, resolve_mapping(path, kind, directory), _stem(path))
