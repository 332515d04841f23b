"""Sweep specs: a declarative grid of variants × seeds over any experiment's dataclass config.

An *example* (an experiment) is a module exposing ``run(config, run_dir) -> dict`` whose ``config`` is a
dataclass (found as the annotation of ``run``'s first parameter, else the module's
``CONFIG`` attribute, else its single ``*Config`` dataclass). A sweep file (JSON or TOML)
names the example, base overrides, the variants and the seeds::

    name = "my-hallway"            # optional: names the sweep (and its default folder runs/ablate-<name>-<time>)
    example = "hallway"            # a registered experiment (skillworks.registry); or explicit "package.module:function"
    seeds = 10                     # the sweep's seeds: range(10); or an explicit list [0, 1, 7]
    seed_field = "seed"            # config field that receives the seed (default "seed")
    retries = 2                    # extra attempts for a run that raises (default 2)

    [base]                         # overrides applied to every variant
    episodes = 100

    [variants.primitives]          # one table per variant: field overrides
    option_set = "primitives"
    [variants.options]
    option_set = "hallway"

Seeds have one meaning: the top-level ``seeds`` are the sweep's seeds, and each (variant,
seed) cell runs exactly one of them — its config gets ``seed_field = <seed>`` and, when the
config has its own ``seeds`` field (an ``int``: a count of runs, as
:class:`~skillworks.tasks.hallway.experiment.HallwayConfig` has), ``seeds = 1``.  So ``seeds``
(and the seed field) may not be set in ``[base]`` or in a variant: that is a
:class:`SweepConfigError` saying to write ``seeds = N`` (or a list) at the top level.
Ten seeds of a sweep are ten cells, each averaged over by the summary.

Every key is checked against the config dataclass (unknown field, wrong type, and the
dataclass's own ``__post_init__`` checks) before anything runs.  Errors name the section as
TOML writes it (``[base]``, ``[variants.A]``, ``[variants."A+H"]``), the key, and the
choices: the config's fields for an unknown key, the allowed values for a ``Literal``.  An
override is charged to the section that holds it; a value the dataclass rejects in a merged
config is charged to ``[base]`` when ``[base]`` alone is rejected the same way, else to the variant.

What may run: ``example`` is either a name registered in :data:`skillworks.registry.EXPERIMENTS` (see
:func:`~skillworks.registry.register_experiment`) or the explicit form ``"package.module:function"`` — which
imports that module (running its top-level code) on purpose.  Anything else (a bare module
name such as ``"this"``, ``"package.module"`` without ``:function``) is a
:class:`SweepConfigError` naming the registered experiments, raised before any import.

Names: variant names and the sweep ``name`` are 1–64 characters of the safe set
``A-Z a-z 0-9 _ . + -``, starting with a letter or digit (so no whitespace, no control
characters, no path separators: a variant names a folder).  They are identifiers, kept as
strings end to end (``"01"`` and ``"1"`` are different variants).  Seeds are ints ≥ 0, and
so is every ``seed`` field of a variant's config.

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
import sys
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from collections.abc import Callable

from ..registry import EXPERIMENTS, NAME, TARGET, register_experiment

__all__ = ["SweepConfigError", "SweepSpec", "EXPERIMENTS", "register_experiment", "load_spec", "resolve_example",
           "build_config", "check_overrides", "init_fields", "check_name", "section"]

NAME_RULE = "1-64 characters of A-Z a-z 0-9 _ . + -, starting with a letter or digit"
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def check_name(what: str, name: Any) -> str:
    """``name`` if it is a safe identifier (:data:`NAME_RULE`), else a SweepConfigError naming ``what``."""
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise SweepConfigError(f"{what} {name!r} is not allowed: use {NAME_RULE} "
                               "(no whitespace or control characters; it names a folder)")
    return name


def _check_seed(where: str, seed: Any) -> None:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepConfigError(f"{where} = {seed!r}: a seed must be an int ≥ 0")
_SWEEP_KEYS = {"example", "seeds", "variants", "base", "seed_field", "retries", "name"}


class SweepConfigError(ValueError):
    """A sweep file or variant that cannot run: unknown key, wrong type, bad seeds, unknown example."""


# --------------------------------------------------------------------------- experiments

def check_example(name: Any, where: str = "example") -> str:
    """``name`` if it may run (registered, or explicit ``module:function``); else SweepConfigError — no import."""
    if isinstance(name, str) and (name in EXPERIMENTS or TARGET.fullmatch(name)):
        return name
    raise SweepConfigError(f"{where} {name!r} is not allowed: name a registered experiment "
                           f"({', '.join(sorted(EXPERIMENTS))}) or give 'package.module:function' explicitly")


def resolve_example(name: str) -> tuple[Callable[..., dict], type]:
    """``(run, ConfigClass)`` of an example: a registered name (:data:`EXPERIMENTS`) or ``"pkg.mod:fn"``."""
    entry = EXPERIMENTS.get(check_example(name))
    target = name if entry is None else entry.run
    if callable(target):
        run = target
        func_name = getattr(run, "__name__", "run")
        module = sys.modules.get(getattr(run, "__module__", None) or "")
        if module is None:
            raise SweepConfigError(f"example {name!r}: {func_name}() is not defined in an importable module; "
                                   "define it in a module file and register or name it as 'module:function'")
    else:
        module_name, _, func_name = target.partition(":")
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as e:
            if e.name != module_name and not module_name.startswith(f"{e.name}."):
                raise
            raise SweepConfigError(f"unknown example {name!r}: no module {module_name}") from None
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


def section(table: str, name: str | None = None) -> str:
    """The TOML header of a sweep file's section: ``[base]``, ``[variants.A]``, ``[variants."A+H"]``."""
    if name is None:
        return f"[{table}]"
    return f"[{table}.{name}]" if _BARE_KEY.fullmatch(name) else f"[{table}.{json.dumps(name)}]"


def check_overrides(config_cls: type, overrides: dict[str, Any], where: str,
                    hidden: tuple[str, ...] = ()) -> dict[str, Any]:
    """``overrides`` checked against ``config_cls``'s fields (names, types, seeds) and coerced.

    ``where`` is the section that holds them (:func:`section`); an unknown key names the
    closest field and the fields one may set (all ``__init__`` fields but ``hidden``).
    """
    fields = {f.name: f for f in dataclasses.fields(config_cls) if f.init}
    try:
        hints = typing.get_type_hints(config_cls)
    except Exception:
        hints = {}
    values = {}
    for key, value in overrides.items():
        if key not in fields:
            choices = sorted(set(fields) - set(hidden))
            close = difflib.get_close_matches(key, choices, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise SweepConfigError(f"{where}: unknown key {key!r} for {config_cls.__name__}{hint}; "
                                   f"fields are {choices}")
        values[key] = _coerce(value, hints.get(key, Any), f"{where} {key}")
        if key == "seed" or key.endswith("_seed"):
            _check_seed(f"{where} {key}", values[key])
    return values


def _rejection(config_cls: type, values: dict[str, Any]) -> str | None:
    """Why ``config_cls(**values)`` raises (its ``__post_init__`` checks), or ``None`` when it builds."""
    try:
        config_cls(**values)
    except (TypeError, ValueError) as e:
        return str(e)
    return None


def build_config(config_cls: type, overrides: dict[str, Any], where: str) -> Any:
    """A ``config_cls`` instance with ``overrides`` checked (:func:`check_overrides`) and applied."""
    values = check_overrides(config_cls, overrides, where)
    why = _rejection(config_cls, values)
    if why is not None:
        raise SweepConfigError(f"{where}: {config_cls.__name__} rejects these values: {why}")
    return config_cls(**values)


def _check_not_seeded(where: str, overrides: dict[str, Any], seed_field: str) -> None:
    """Seeds come from the top-level ``seeds`` only: refuse ``seeds`` and the seed field in a section."""
    if seed_field in overrides:
        raise SweepConfigError(f"{where}: {seed_field!r} is set by the top-level 'seeds' (each cell runs one "
                               f"of them); remove it and list the seeds at the top level, e.g. "
                               f"seeds = [{overrides[seed_field]!r}]")
    if "seeds" in overrides:
        raise SweepConfigError(f"{where}: 'seeds' may not be set here: the top-level 'seeds' are the sweep's "
                               "seeds and each cell runs one of them (a config's own 'seeds' count is set "
                               "to 1); remove it and write the sweep's seeds at the top level, e.g. "
                               "seeds = 10 or seeds = [0, 3, 7]")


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
    def from_dict(cls, data: dict[str, Any], source: str = "sweep") -> SweepSpec:
        """Check the shape of a parsed sweep file (keys, seeds, variant names)."""
        if not isinstance(data, dict):
            raise SweepConfigError(f"{source}: a sweep is a table/object, got {type(data).__name__}")
        unknown = sorted(set(data) - _SWEEP_KEYS)
        if unknown:
            close = [m for key in unknown for m in difflib.get_close_matches(key, sorted(_SWEEP_KEYS), n=1)]
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise SweepConfigError(f"{source}: unknown key(s) {unknown} at the top level{hint}; a sweep has "
                                   f"{sorted(_SWEEP_KEYS)}, and config fields go in [base] or [variants.<name>]")
        for key in ("example", "variants", "seeds"):
            if key not in data:
                raise SweepConfigError(f"{source}: missing {key!r}")
        check_example(data["example"], f"{source}: example")
        seeds = data["seeds"]
        if isinstance(seeds, int) and not isinstance(seeds, bool):
            if seeds < 1:
                raise SweepConfigError(f"{source}: 'seeds' = {seeds}; need at least one seed")
            seeds = list(range(seeds))
        if (not isinstance(seeds, list) or not seeds
                or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)):
            raise SweepConfigError(f"{source}: 'seeds' must be a positive int or a non-empty list of ints, "
                                   f"got {data['seeds']!r}")
        for i, seed in enumerate(seeds):
            _check_seed(f"{source}: seeds[{i}]", seed)
        if len(set(seeds)) != len(seeds):
            raise SweepConfigError(f"{source}: 'seeds' lists a seed twice: {seeds}")
        retries = data.get("retries", 2)
        if not isinstance(retries, int) or isinstance(retries, bool) or retries < 0:
            raise SweepConfigError(f"{source}: 'retries' must be an int ≥ 0, got {retries!r}")
        seed_field = data.get("seed_field", "seed")
        if not isinstance(seed_field, str) or not seed_field.isidentifier():
            raise SweepConfigError(f"{source}: 'seed_field' = {seed_field!r} must be a config field name")
        base = data.get("base", {})
        if not isinstance(base, dict):
            raise SweepConfigError(f"{source}: [base] must be a table of overrides, got {type(base).__name__}")
        _check_not_seeded(f"{source}: {section('base')}", base, seed_field)
        variants = data["variants"]
        if not isinstance(variants, dict) or not variants:
            raise SweepConfigError(f"{source}: 'variants' must be a non-empty table of name → overrides")
        for vname, overrides in variants.items():
            check_name(f"{source}: variant name", vname)
            if not isinstance(overrides, dict):
                raise SweepConfigError(f"{source}: {section('variants', vname)} must be a table of overrides, "
                                       f"got {type(overrides).__name__}")
            _check_not_seeded(f"{source}: {section('variants', vname)}", overrides, seed_field)
        name = data.get("name")
        if name is not None:
            check_name(f"{source}: sweep name", name)
        return cls(example=data["example"], variants={k: dict(v) for k, v in variants.items()},
                   seeds=list(seeds), base=dict(base), seed_field=seed_field, retries=retries, name=name)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def to_toml(self, header: str | None = None) -> str:
        """The spec as a TOML sweep file (written by ``tomli_w``; ``load_spec`` reads it back to an equal spec).

        ``header`` becomes leading ``#`` comment lines; an unset ``name`` is left out (TOML has no null);
        seeds ``0, 1, …, n-1`` are written as the count ``seeds = n``.
        """
        import tomli_w

        seeds = len(self.seeds) if self.seeds == list(range(len(self.seeds))) else list(self.seeds)
        data = {**({"name": self.name} if self.name is not None else {}), "example": self.example,
                "seeds": seeds, "seed_field": self.seed_field, "retries": self.retries,
                "base": dict(self.base), "variants": {k: dict(v) for k, v in self.variants.items()}}
        try:
            text = tomli_w.dumps(data)
        except TypeError as e:
            raise SweepConfigError(f"sweep {self.name or self.example!r} has no TOML form: {e}") from None
        comment = "".join(f"# {line}\n" for line in header.splitlines()) if header else ""
        return comment + text

    def configs(self) -> dict[tuple[str, int], Any]:
        """Every (variant, seed) config, validated against the example's dataclass (runs nothing).

        A cell's config is ``[base]``, then the variant's overrides, then ``seed_field = seed``
        and, when the config has an ``int`` field ``seeds``, ``seeds = 1`` (the module docstring).
        """
        _, config_cls = resolve_example(self.example)
        names = {f.name for f in dataclasses.fields(config_cls) if f.init}
        if self.seed_field not in names:
            raise SweepConfigError(f"example {self.example!r}: {config_cls.__name__} has no seed field "
                                   f"{self.seed_field!r}; set 'seed_field' to one of {sorted(names)}")
        try:
            counts = typing.get_type_hints(config_cls).get("seeds") is int
        except Exception:
            counts = False
        fixed = {"seeds": 1} if counts and "seeds" in names and self.seed_field != "seeds" else {}
        hidden = (self.seed_field, *fixed)
        _check_not_seeded(section("base"), self.base, self.seed_field)
        base = check_overrides(config_cls, self.base, section("base"), hidden)
        out = {}
        for vname, overrides in self.variants.items():
            where = section("variants", vname)
            _check_not_seeded(where, overrides, self.seed_field)
            merged = {**base, **check_overrides(config_cls, overrides, where, hidden), **fixed}
            for seed in self.seeds:
                _check_seed(f"{where} {self.seed_field}", seed)
                cell = {**merged, self.seed_field: seed}
                why = _rejection(config_cls, cell)
                if why is not None:
                    alone = _rejection(config_cls, {**base, **fixed, self.seed_field: seed})
                    owner = section("base") if alone == why else where
                    raise SweepConfigError(f"{owner}: {config_cls.__name__} rejects these values: {why}")
                out[(vname, seed)] = config_cls(**cell)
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
