"""Sweep specs: a declarative grid of variants × seeds over any experiment's dataclass config.

An *example* (an experiment) is a module exposing ``run(config, run_dir) -> dict`` whose ``config`` is a
dataclass (found as the annotation of ``run``'s first parameter, else the module's
``CONFIG`` attribute, else its single ``*Config`` dataclass). A sweep file (JSON or TOML)
names the example, base overrides, the variants and the seeds::

    example = "hallway"            # skillworks.experiments.hallway; or "package.module[:function]"
    seeds = 10                     # range(10); or an explicit list [0, 1, 7]
    seed_field = "seed"            # config field that receives the seed (default "seed")
    retries = 2                    # extra attempts for a run that raises (default 2)

    [base]                         # overrides applied to every variant
    episodes = 100

    [variants.primitives]          # one table per variant: field overrides
    option_set = "primitives"
    [variants.options]
    option_set = "hallway"

Every key is checked against the config dataclass (unknown field, wrong type, and the
dataclass's own ``__post_init__`` checks) before anything runs.

This module holds the spec (:class:`SweepSpec`, :func:`load_spec`) and its checks against
the experiment's config (:func:`resolve_example`, :func:`build_config`).
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
import inspect
import json
import os
import re
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

__all__ = ["SweepConfigError", "SweepSpec", "load_spec", "resolve_example", "build_config", "init_fields"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
_SPEC_KEYS = {"example", "seeds", "variants", "base", "seed_field", "retries", "name"}


class SweepConfigError(ValueError):
    """A sweep file or variant that cannot run: unknown key, wrong type, bad seeds, unknown example."""


# --------------------------------------------------------------------------- experiments

def resolve_example(name: str) -> tuple[Callable[..., dict], type]:
    """``(run, ConfigClass)`` of an example: ``"hallway"`` → ``skillworks.experiments.hallway``; ``"pkg.mod[:fn]"``."""
    module_name, _, func_name = name.partition(":")
    candidates = [module_name] if "." in module_name else [f"skillworks.experiments.{module_name}", module_name]
    module = None
    for candidate in candidates:
        try:
            module = importlib.import_module(candidate)
            break
        except ModuleNotFoundError as e:
            if e.name != candidate and not candidate.startswith(f"{e.name}."):
                raise
    if module is None:
        raise SweepConfigError(f"unknown example {name!r}: no module {' or '.join(candidates)}")
    func_name = func_name or "run"
    run = getattr(module, func_name, None)
    if not callable(run):
        raise SweepConfigError(f"example {name!r}: module {module.__name__} has no function {func_name}()")
    config_cls = _config_class(module, run)
    if config_cls is None:
        raise SweepConfigError(f"example {name!r}: cannot find its config dataclass (annotate the first "
                               f"parameter of {func_name}() or set CONFIG in {module.__name__})")
    return run, config_cls


def _config_class(module: types.ModuleType, run: Callable) -> type | None:
    try:
        hints = typing.get_type_hints(run)
    except Exception:  # unresolvable annotations: fall back to the module's attributes
        hints = {}
    params = list(inspect.signature(run).parameters.values())
    if params and dataclasses.is_dataclass(hints.get(params[0].name)):
        return hints[params[0].name]
    annotation = params[0].annotation if params else None
    if isinstance(annotation, str):
        annotation = annotation.strip("'\"")
    if isinstance(annotation, str) and "." in annotation:  # "package.module.Class": imported only now
        module_name, _, cls_name = annotation.rpartition(".")
        try:
            cls = getattr(importlib.import_module(module_name), cls_name, None)
        except ImportError as e:
            raise SweepConfigError(f"{run.__module__}.{run.__name__}: cannot import its config {annotation} "
                                   f"({e})") from None
        if dataclasses.is_dataclass(cls):
            return cls
    config = getattr(module, "CONFIG", None)
    if dataclasses.is_dataclass(config):
        return config if isinstance(config, type) else type(config)
    found = [obj for key, obj in vars(module).items()
             if key.endswith("Config") and isinstance(obj, type) and dataclasses.is_dataclass(obj)
             and obj.__module__ == module.__name__]
    return found[0] if len(found) == 1 else None


# --------------------------------------------------------------------------- validation

def _coerce(value: Any, tp: Any, where: str) -> Any:
    """``value`` converted to annotation ``tp`` (list → tuple, int → float) or SweepConfigError."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is Any or tp is object:
        return value
    if origin in (typing.Union, types.UnionType):
        errors = []
        for option in args:
            try:
                return _coerce(value, option, where)
            except SweepConfigError as e:
                errors.append(str(e))
        raise SweepConfigError(f"{where}: {value!r} matches none of {_type_name(tp)}")
    if tp is type(None):
        if value is None:
            return None
        raise SweepConfigError(f"{where}: expected None, got {value!r}")
    if origin is typing.Literal:
        if value in args and not (isinstance(value, bool) != any(isinstance(a, bool) for a in args if a == value)):
            return value
        raise SweepConfigError(f"{where}: {value!r} is not one of {list(args)}")
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise SweepConfigError(f"{where}: expected a bool, got {type(value).__name__} {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise SweepConfigError(f"{where}: expected an int, got {type(value).__name__} {value!r}")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise SweepConfigError(f"{where}: expected a float, got {type(value).__name__} {value!r}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise SweepConfigError(f"{where}: expected a str, got {type(value).__name__} {value!r}")
    if origin in (tuple, list) or tp in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise SweepConfigError(f"{where}: expected a {_type_name(tp)}, got {type(value).__name__} {value!r}")
        container = origin or tp
        if not args:
            return container(value)
        if container is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            if len(args) != len(value):
                raise SweepConfigError(f"{where}: expected {len(args)} items ({_type_name(tp)}), got {len(value)}")
            return tuple(_coerce(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        return container(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise SweepConfigError(f"{where}: expected a table/dict, got {type(value).__name__} {value!r}")
        if len(args) == 2:
            return {_coerce(k, args[0], f"{where} key"): _coerce(v, args[1], f"{where}[{k!r}]")
                    for k, v in value.items()}
        return dict(value)
    if isinstance(tp, type):
        if isinstance(value, tp):
            return value
        raise SweepConfigError(f"{where}: expected {tp.__name__}, got {type(value).__name__} {value!r}")
    return value  # an annotation we cannot check (TypeVar, callable protocols): pass through


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) if isinstance(tp, type) else str(tp).replace("typing.", "")


def init_fields(config: Any) -> dict[str, Any]:
    """The ``__init__`` fields of a config instance by name (what rebuilds it in a worker)."""
    return {f.name: getattr(config, f.name) for f in dataclasses.fields(config) if f.init}


def build_config(config_cls: type, overrides: dict[str, Any], where: str) -> Any:
    """A ``config_cls`` instance with ``overrides`` checked (names, types) and applied."""
    fields = {f.name: f for f in dataclasses.fields(config_cls) if f.init}
    try:
        hints = typing.get_type_hints(config_cls)
    except Exception:
        hints = {}
    values = {}
    for key, value in overrides.items():
        if key not in fields:
            close = difflib.get_close_matches(key, list(fields), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise SweepConfigError(f"{where}: unknown key {key!r} for {config_cls.__name__}{hint}; "
                                   f"fields are {sorted(fields)}")
        values[key] = _coerce(value, hints.get(key, Any), f"{where}.{key}")
    try:
        return config_cls(**values)
    except (TypeError, ValueError) as e:
        raise SweepConfigError(f"{where}: {config_cls.__name__} rejects these values: {e}") from None


@dataclass
class SweepSpec:
    """A validated sweep: example name, base overrides, variants (name → overrides), seeds."""

    example: str
    variants: dict[str, dict[str, Any]]
    seeds: list[int]
    base: dict[str, Any] = field(default_factory=dict)
    seed_field: str = "seed"
    retries: int = 2
    name: str | None = None

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "sweep") -> "SweepSpec":
        """Check the shape of a parsed sweep file (keys, seeds, variant names)."""
        if not isinstance(data, dict):
            raise SweepConfigError(f"{source}: a sweep is a table/object, got {type(data).__name__}")
        unknown = sorted(set(data) - _SPEC_KEYS)
        if unknown:
            raise SweepConfigError(f"{source}: unknown key(s) {unknown}; a sweep has {sorted(_SPEC_KEYS)}")
        for key in ("example", "variants", "seeds"):
            if key not in data:
                raise SweepConfigError(f"{source}: missing {key!r}")
        if not isinstance(data["example"], str) or not data["example"]:
            raise SweepConfigError(f"{source}: 'example' must be a module name string")
        seeds = data["seeds"]
        if isinstance(seeds, int) and not isinstance(seeds, bool):
            if seeds < 1:
                raise SweepConfigError(f"{source}: 'seeds' = {seeds}; need at least one seed")
            seeds = list(range(seeds))
        if (not isinstance(seeds, list) or not seeds
                or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)):
            raise SweepConfigError(f"{source}: 'seeds' must be a positive int or a non-empty list of ints, "
                                   f"got {data['seeds']!r}")
        if len(set(seeds)) != len(seeds):
            raise SweepConfigError(f"{source}: 'seeds' lists a seed twice: {seeds}")
        variants = data["variants"]
        if not isinstance(variants, dict) or not variants:
            raise SweepConfigError(f"{source}: 'variants' must be a non-empty table of name → overrides")
        for vname, overrides in variants.items():
            if not _NAME.match(vname):
                raise SweepConfigError(f"{source}: variant name {vname!r} must match {_NAME.pattern} "
                                       "(it names a folder)")
            if not isinstance(overrides, dict):
                raise SweepConfigError(f"{source}: variant {vname!r} must be a table of overrides, "
                                       f"got {type(overrides).__name__}")
        base = data.get("base", {})
        if not isinstance(base, dict):
            raise SweepConfigError(f"{source}: 'base' must be a table of overrides")
        retries = data.get("retries", 2)
        if not isinstance(retries, int) or isinstance(retries, bool) or retries < 0:
            raise SweepConfigError(f"{source}: 'retries' must be an int ≥ 0, got {retries!r}")
        seed_field = data.get("seed_field", "seed")
        if not isinstance(seed_field, str):
            raise SweepConfigError(f"{source}: 'seed_field' must be a string")
        name = data.get("name")
        if name is not None and (not isinstance(name, str) or not _NAME.match(name)):
            raise SweepConfigError(f"{source}: 'name' must match {_NAME.pattern}, got {name!r}")
        return cls(example=data["example"], variants={k: dict(v) for k, v in variants.items()},
                   seeds=list(seeds), base=dict(base), seed_field=seed_field, retries=retries, name=name)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def configs(self) -> dict[tuple[str, int], Any]:
        """Every (variant, seed) config, validated against the example's dataclass (runs nothing)."""
        _, config_cls = resolve_example(self.example)
        names = {f.name for f in dataclasses.fields(config_cls)}
        if self.seed_field not in names:
            raise SweepConfigError(f"example {self.example!r}: {config_cls.__name__} has no seed field "
                                   f"{self.seed_field!r}; set 'seed_field'")
        out = {}
        for vname, overrides in self.variants.items():
            if self.seed_field in overrides or self.seed_field in self.base:
                raise SweepConfigError(f"variant {vname!r}: {self.seed_field!r} is set by 'seeds', not by overrides")
            merged = {**self.base, **overrides}
            build_config(config_cls, merged, f"variants.{vname}")
            for seed in self.seeds:
                out[(vname, seed)] = build_config(config_cls, {**merged, self.seed_field: seed},
                                                  f"variants.{vname}")
        return out


def load_spec(path: str | os.PathLike) -> SweepSpec:
    """Parse a ``.toml`` or ``.json`` sweep file into a :class:`SweepSpec` (shape checked)."""
    path = Path(path)
    if not path.exists():
        raise SweepConfigError(f"no sweep file {path}")
    text = path.read_text(encoding="utf-8")
    try:
        if path.suffix == ".toml":
            import tomllib

            data = tomllib.loads(text)
        elif path.suffix == ".json":
            data = json.loads(text)
        else:
            raise SweepConfigError(f"{path}: a sweep file is .toml or .json")
    except (ValueError, TypeError) as e:
        if isinstance(e, SweepConfigError):
            raise
        raise SweepConfigError(f"{path}: cannot parse: {e}") from None
    return SweepSpec.from_dict(data, source=str(path))
