"""The one typed-YAML reader (scenario files, `--set` values, motion files, sweep grids).

Two steps: `load` turns text into plain data (PyYAML's safe loader with YAML 1.2 floats and
booleans), `read_typed` turns plain data into a dataclass tree, strictly: unknown keys,
missing required keys (field metadata {"required": True}), wrong types and non-finite
numbers fail with a ConfigError naming where the value came from (the file, or the `--set`
argument), the dotted key and the reason. Every dataclass is built by its constructor, so
its __post_init__ checks run on the values read (their ConfigError gets the same prefix).

PyYAML implements YAML 1.1, where `1e4`, `1e-6` and `5.0e-6` are strings (a float needs a
dot and a signed exponent), so a weight written as 1e-6 in a scenario file or given as
`--set controller.ik.com_weight=1e4` would fail the type check as "not a number". This
loader reads them as YAML 1.2 does: as floats. Likewise YAML 1.1 reads yes/no/on/off as
booleans, so `--set controller.region.mode=off` arrived as False and was refused; here only
true/false (any case spelling YAML 1.2 allows) are booleans and `off` is the string "off".
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from collections.abc import Callable
from pathlib import Path

import yaml

from mcc_drake.errors import ConfigError

#: key -> where its value came from (a file path, or e.g. "--set"); used in error messages.
Origin = Callable[[str], str]


class _Loader(yaml.SafeLoader):
    pass


_FLOAT_12 = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
# The implicit resolvers are per first character: replace the float one for every start.
_Loader.yaml_implicit_resolvers = {
    ch: [(tag, rx) for tag, rx in resolvers
         if tag not in ("tag:yaml.org,2002:float", "tag:yaml.org,2002:bool")]
    for ch, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789."))
_BOOL_12 = re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$")
_Loader.add_implicit_resolver("tag:yaml.org,2002:bool", _BOOL_12, list("tTfF"))


def load(text: str) -> object:
    """yaml.safe_load(text) with YAML 1.2 floats (1e4, 1e-6, 5.0e-6 are floats) and booleans
    (only true/false: yes, no, on, off are strings)."""
    return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)


def read_text(path: str | Path, what: str) -> object:
    """The plain data of a YAML file; ConfigError "<path>: cannot read <what>: <reason>"."""
    try:
        return load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as e:
        raise ConfigError(f"{path}: cannot read {what}: {e}") from None


class FieldError(Exception):
    """A bad value at the dotted `key`: `problem` says why; `text` is the message without
    where the value came from (the reader adds that)."""

    def __init__(self, key: str, problem: str, *, value: object = None,
                 show_value: bool = False) -> None:
        super().__init__(key, problem)
        self.key, self.problem = key, problem
        label = key or "top level"
        if problem.startswith("unknown key"):
            self.text = problem  # names the key itself
        elif show_value:
            self.text = f"{label}={value!r}: {problem}"
        else:
            self.text = f"{label}: {problem}"


def _bad(key: str, value: object, expected: str) -> FieldError:
    return FieldError(key, f"not {expected}", value=value, show_value=True)


def convert(value: object, tp: object, key: str = "") -> object:
    """Plain YAML data -> an instance of the type tp (dataclass, list[T], dict[str, T],
    T | None, float, int, bool, str); FieldError on the first problem."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return convert(value, inner, key)
    if dataclasses.is_dataclass(tp):
        return _convert_dataclass(value, tp, key)
    if origin is list:
        if not isinstance(value, list):
            raise _bad(key, value, "a list")
        return [convert(v, args[0], f"{key}[{i}]") for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise _bad(key, value, "a mapping")
        return {str(k): convert(v, args[1], f"{key}.{k}") for k, v in value.items()}
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _bad(key, value, "a number")
        if not math.isfinite(value):
            raise _bad(key, value, "a finite number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _bad(key, value, "an integer")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise _bad(key, value, "true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise _bad(key, value, "a string")
        return value
    raise FieldError(key, f"unsupported schema type {tp!r}")


def _convert_dataclass(value: object, cls: type, key: str) -> object:
    if not isinstance(value, dict):
        raise _bad(key, value, f"a mapping ({cls.__name__})")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for k in value:
        if str(k) not in fields:
            sub = f"{key}.{k}" if key else str(k)
            raise FieldError(sub, f"unknown key {sub!r} (known: {', '.join(fields)})")
    kwargs = {}
    for name, f in fields.items():
        sub = f"{key}.{name}" if key else name
        if name in value:
            kwargs[name] = convert(value[name], hints[name], sub)
        elif f.metadata.get("required"):
            raise FieldError(sub, "missing required key")
    try:
        return cls(**kwargs)
    except ConfigError as e:
        raise FieldError(key, str(e)) from None


def message(origin: Origin, e: FieldError) -> str:
    """One line: where the value came from (`FILE: ` or `--set `), the key, the problem."""
    where = origin(e.key)
    return f"{where}{' ' if where.startswith('--') else ': '}{e.text}"


T = typing.TypeVar("T")


def read_typed(data: object, schema: type[T], origin: Origin) -> T:
    """The schema instance of plain data; ConfigError (one line, see `message`) otherwise."""
    try:
        return convert(data, schema)
    except FieldError as e:
        raise ConfigError(message(origin, e)) from None
