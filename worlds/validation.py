"""Declared parameters: one declaration per parameter gives its check, its error message and its row on the limits page.

A constructor states what each parameter may be, once, beside its signature::

    @declare(slip=real(ge=0, lt=1), goal_reward=real(), max_episode_steps=optional(integer(ge=1)))
    def __init__(self, layout, slip=1 / 3, goal_reward=1.0, max_episode_steps=None): ...

When the object is built, :func:`declare` binds the call's arguments (defaults included),
checks every declared one against its declaration and calls the constructor with the
checked values (an ``int`` given for a real parameter arrives as a ``float``).  Nothing is
checked after construction: ``step`` and the learners' inner loops never pay for it.

The declarations (``real``, ``integer``, ``choice``, ``optional``) are `pydantic
<https://docs.pydantic.dev>`_ v2 types in strict mode, checked by a cached ``TypeAdapter``.
pydantic is used rather than hand-written checks because one declaration then yields the
check (about 0.3 µs), the message and a JSON schema, from which :func:`describe` writes
both the error's "allowed" clause and the limits page (:func:`limits_table`), so the two
cannot disagree.  Strict mode is what a numeric setting needs: a bool is not a number,
``"0.5"`` is not a number, and NaN and ±inf are not finite numbers.  numpy integers and
floats are taken as the Python numbers they hold; ``numpy.bool_`` is refused like ``bool``.

A refusal is a :class:`ParameterTypeError` (a ``TypeError``, and a ``ValueError`` as well: the
value's type is not allowed) or an :class:`InvalidParameter` (a ``ValueError``: the type is
right, the value is outside its range, or a :class:`Pair` of parameters is out of order).  Both messages read
``<Owner>: <parameter> = <value>: must be <what is allowed>``.

Size-like parameters (substeps, environments, layout cells, repetitions, workers) are
declared with an upper bound from :data:`LIMITS`, checked before anything is allocated.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import UnionType
from typing import Annotated, Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

import numpy as np
from pydantic import Field, Strict, TypeAdapter, ValidationError

__all__ = ["InvalidParameter", "ParameterTypeError", "real", "integer", "sizes", "choice", "optional", "flag", "Pair",
           "declare", "declare_fields", "check", "check_fields", "check_options", "field_specs", "check_folder",
           "describe", "declarations", "limits_table", "LIMITS", "check_table", "max_workers", "field_hints", "field_kind"]

F = TypeVar("F", bound=Callable[..., Any])

LIMITS: dict[str, int] = {
    "substeps": 1_000,
    "n_envs": 1 << 20,
    "layout_cells": 1 << 24,
    "bootstrap_reps": 1_000_000,
    "horizon": 1 << 30,
    "size": 1 << 20,
    "table": 1 << 27,
    "width": 4096,
}
"""The documented upper bound of each kind of size-like parameter, checked before any allocation:
physics substeps per step; environments of a batched world; free cells of a layout (4096 × 4096);
bootstrap repetitions; an episode's step limit; any other size (basis functions, dimensions); the entries of
a table of values or a buffer (rows × columns: 1 GiB of float64); a network layer's width."""


def check_table(rows: int, columns: int, owner: str = "") -> None:
    """Refuse a ``rows × columns`` table of values above ``LIMITS["table"]`` entries, before it is allocated."""
    if rows * columns > LIMITS["table"]:
        raise InvalidParameter(f"{owner + ': ' if owner else ''}a table of {rows:,} × {columns:,} = {rows * columns:,} "
                               f"entries: must be at most {LIMITS['table']:,}")


class InvalidParameter(ValueError):
    """A parameter of an allowed type whose value is outside what is allowed (or a pair out of order)."""


class ParameterTypeError(InvalidParameter, TypeError):
    """A parameter whose type is not allowed: a bool, a string or ``None`` where a number belongs, …

    It is a ``TypeError``, and also an :class:`InvalidParameter` (a ``ValueError``), so that the
    library's one rule holds for every bad setting: ``except ValueError`` catches it."""


def real(*, ge: float | None = None, gt: float | None = None, le: float | None = None,
         lt: float | None = None) -> Any:
    """A finite real number (an ``int`` or ``float``, never a bool or a string) within the given bounds."""
    return Annotated[float, Strict(), Field(allow_inf_nan=False, ge=ge, gt=gt, le=le, lt=lt)]


def integer(*, ge: int | None = None, le: int | None = None) -> Any:
    """An integer (a Python or numpy integer, never a bool, a float or a string) within the given bounds."""
    return Annotated[int, Strict(), Field(ge=ge, le=le)]


def sizes(*, le: int, ge: int = 1, max_length: int = 16) -> Any:
    """A sequence (tuple or list, not a string) of at most ``max_length`` integers in ``[ge, le]``, given back as
    a tuple: layer widths, say."""
    return Annotated[tuple[integer(ge=ge, le=le), ...], Field(max_length=max_length)]


def choice(*options: str) -> Any:
    """One of the strings ``options`` (listed sorted: ``typing.Literal`` treats two orders as one type, so
    the words must not depend on which was declared first)."""
    return Literal[tuple(sorted(options))]


def optional(spec: Any) -> Any:
    """``spec`` or ``None``."""
    return spec | None


def flag() -> Any:
    """A bool (``True`` or ``False``; ``numpy.bool_`` too, never ``0``, ``1`` or a string)."""
    return Annotated[bool, Strict()]


def max_workers() -> int:
    """The number of cores this process may use: the upper bound of every ``workers`` setting."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


@dataclass(frozen=True)
class Pair:
    """Two declared parameters that must be ordered: ``low ≤ high`` (``low < high`` when ``strict``)."""

    low: str
    high: str
    strict: bool = False

    def check(self, owner: str, values: dict[str, Any]) -> None:
        lo, hi = values.get(self.low), values.get(self.high)
        if lo is None or hi is None:
            return
        if (lo >= hi) if self.strict else (lo > hi):
            raise InvalidParameter(f"{owner}: {self.low} = {lo!r} and {self.high} = {hi!r}: must be "
                                   f"{self.low} {'<' if self.strict else '≤'} {self.high}")


@functools.cache
def _adapter(spec: Any) -> TypeAdapter:
    return TypeAdapter(spec)


def _number(value: float) -> str:
    return str(int(value)) if float(value).is_integer() and abs(value) < 1e15 else f"{value:.6g}"


def _bound(schema: dict[str, Any]) -> str:
    kind = {"number": "a finite real number", "integer": "an integer", "boolean": "a bool"}.get(schema.get("type"))
    if "enum" in schema or "const" in schema:
        values = schema.get("enum", [schema.get("const")])
        return "one of " + ", ".join(repr(v) for v in values)
    if kind is None:
        return "a value of the declared type"
    lo = (f"[{_number(schema['minimum'])}" if "minimum" in schema else
          f"({_number(schema['exclusiveMinimum'])}" if "exclusiveMinimum" in schema else None)
    hi = (f"{_number(schema['maximum'])}]" if "maximum" in schema else
          f"{_number(schema['exclusiveMaximum'])})" if "exclusiveMaximum" in schema else None)
    if lo and hi:
        return f"{kind} in {lo}, {hi}"
    if lo:
        return f"{kind} {'≥' if lo[0] == '[' else '>'} {lo[1:]}"
    if hi:
        return f"{kind} {'≤' if hi[-1] == ']' else '<'} {hi[:-1]}"
    return kind


def describe(spec: Any) -> str:
    """What ``spec`` allows, in words, from its JSON schema: ``"a finite real number in [0, 1)"``, ``"… or None"``."""
    schema = _adapter(spec).json_schema()
    if schema.get("type") == "array":
        items = _bound(schema["items"]).replace("an integer", "integers").replace("a finite real number",
                                                                                "finite real numbers")
        return f"a sequence of at most {schema.get('maxItems', 'any number of')} {items}"
    parts = schema.get("anyOf", [schema])
    words = [_bound(p) for p in parts if p.get("type") != "null"]
    if len(words) < len(parts):
        words.append("None")
    return " or ".join(words)


_TYPE_ERRORS = {"float_type", "int_type", "bool_type", "literal_error", "none_required", "is_instance_of",
                "string_type", "tuple_type"}


def check(value: Any, spec: Any, name: str, owner: str = "") -> Any:
    """``value`` checked against ``spec`` (numpy scalars taken as Python numbers); a refusal names ``owner``,
    ``name``, the value and :func:`describe`'s words."""
    if isinstance(value, np.integer):
        value = int(value)
    elif isinstance(value, np.floating):
        value = float(value)
    elif isinstance(value, np.bool_):
        value = bool(value)
    try:
        return _adapter(spec).validate_python(value)
    except ValidationError as e:
        kinds = {err["type"] for err in e.errors()}
        where = f"{owner}: " if owner else ""
        shown = repr(value) if not isinstance(value, float) or math.isfinite(value) else str(value)
        message = f"{where}{name} = {shown[:80]}: must be {describe(spec)}"
        if kinds <= _TYPE_ERRORS:
            raise ParameterTypeError(f"{message} (got {type(value).__name__})") from None
        raise InvalidParameter(message) from None


_DECLARED: dict[str, tuple[Callable[..., Any], dict[str, Any], tuple[Pair, ...]]] = {}


def _named(specs: dict[str, Any], pairs: tuple[Pair, ...]) -> list[str]:
    """Every parameter a declaration names: its specs' and its pairs'."""
    return [*specs, *(p.low for p in pairs), *(p.high for p in pairs)]


def declare(*pairs: Pair, **specs: Any) -> Callable[[F], F]:
    """Check the declared parameters of the decorated function (a constructor, usually) each time it is called.

    ``specs`` maps parameter names to declarations; ``pairs`` are orderings among them.  A
    name that is not a parameter of the function is a mistake in the declaration and is
    refused when the module is imported.
    """
    def decorate(fn: F) -> F:
        signature = inspect.signature(fn)
        unknown = [n for n in _named(specs, pairs) if n not in signature.parameters]
        if unknown:
            raise TypeError(f"declare: {fn.__qualname__} has no parameter {unknown[0]!r}")
        qualname = fn.__qualname__.split("<locals>.")[-1]
        owner = qualname.removesuffix(".__init__")
        if "." not in qualname:  # a function: named with its module, as in checkpoint.load
            owner = f"{fn.__module__.rsplit('.', 1)[-1]}.{owner}"

        @functools.wraps(fn)
        def checked(*args: Any, **kwargs: Any) -> Any:
            bound = signature.bind(*args, **kwargs)
            bound.apply_defaults()
            arguments = bound.arguments
            for name, spec in specs.items():
                arguments[name] = check(arguments[name], spec, name, owner)
            for pair in pairs:
                pair.check(owner, arguments)
            return fn(*bound.args, **bound.kwargs)

        checked.__declared__ = (specs, pairs)  # type: ignore[attr-defined]
        _DECLARED[f"{fn.__module__}.{fn.__qualname__}"] = (checked, specs, pairs)
        return checked  # type: ignore[return-value]

    return decorate


def declare_fields(*pairs: Pair, **specs: Any) -> Callable[[type], type]:
    """A dataclass whose fields are checked by :func:`check_fields` (with ``specs`` and ``pairs``) when an
    instance is made, before the class's own ``__post_init__`` runs; its declarations join the limits page.

    Put it above ``@dataclass``.
    """
    def decorate(cls: type) -> type:
        unknown = [n for n in _named(specs, pairs) if n not in {f.name for f in dataclasses.fields(cls)}]
        if unknown:
            raise TypeError(f"declare_fields: {cls.__qualname__} has no field {unknown[0]!r}")
        inherited, inherited_pairs = getattr(cls, "__declared_fields__", ({}, ()))
        cls.__declared_fields__ = ({**inherited, **specs}, (*inherited_pairs, *pairs))  # type: ignore[attr-defined]
        own = cls.__dict__.get("__post_init__")
        if own is not None:
            @functools.wraps(own)
            def post_init(self: Any, *args: Any) -> None:
                check_fields(self)
                own(self, *args)

            cls.__post_init__ = post_init  # type: ignore[attr-defined]
        else:
            init = cls.__init__

            @functools.wraps(init)
            def checked_init(self: Any, *args: Any, **kwargs: Any) -> None:
                init(self, *args, **kwargs)
                check_fields(self)

            cls.__init__ = checked_init  # type: ignore[method-assign]
        _DECLARED[f"{cls.__module__}.{cls.__qualname__}"] = (cls, *cls.__declared_fields__)  # type: ignore[attr-defined]
        return cls

    return decorate


def declarations() -> dict[str, tuple[dict[str, Any], tuple[Pair, ...]]]:
    """Every declared function of the modules imported so far: ``"module.Qualname.__init__"`` → (specs, pairs)."""
    return {key: (specs, pairs) for key, (_, specs, pairs) in _DECLARED.items()}


def limits_table(modules: tuple[str, ...] = ("worlds.", "options.", "skills.", "skillworks.")) -> str:
    """The declared parameters as a Markdown table (owner, parameter, what is allowed), sorted by owner.

    ``modules`` keeps the declarations of modules whose name starts with one of them (the library's four
    packages by default).  The limits page of the docs holds this table, and a test regenerates it.
    """
    rows = ["| where | parameter | allowed |", "|---|---|---|"]
    for key in sorted(_DECLARED):
        target, specs, pairs = _DECLARED[key]
        if not key.startswith(modules):
            continue
        owner = key.removesuffix(".__init__")
        if isinstance(target, type):
            specs, names, pairs = field_specs(target)
            rows += [f"| `{owner}` | `{name}` | names, each at most once |" for name in sorted(names)]
        for name, spec in specs.items():
            rows.append(f"| `{owner}` | `{name}` | {describe(spec)} |")
        for pair in pairs:
            rows.append(f"| `{owner}` | `{pair.low}`, `{pair.high}` | {pair.low} {'<' if pair.strict else '≤'} "
                        f"{pair.high} |")
    return "\n".join(rows) + "\n"


def _unannotated(annotation: Any) -> Any:
    """``annotation`` without ``Annotated[…]`` (tyro's markers and other metadata)."""
    while get_origin(annotation) is Annotated:
        annotation = get_args(annotation)[0]
    return annotation


def _field_spec(annotation: Any) -> Any | None:
    """The declaration a dataclass field's annotation implies (``int`` → :func:`integer`, ``float`` → :func:`real`,
    ``bool`` → :func:`flag`, a ``Literal`` → :func:`choice`, each ``| None`` too); ``None`` for other types."""
    annotation = _unannotated(annotation)
    args = get_args(annotation)
    if get_origin(annotation) in (Union, UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        inner = _field_spec(rest[0]) if len(rest) == 1 else None
        return None if inner is None else optional(inner)
    if get_origin(annotation) is Literal:
        return choice(*get_args(annotation))
    return {int: integer(), float: real(), bool: flag()}.get(annotation)


def _is_name_tuple(annotation: Any) -> bool:
    annotation = _unannotated(annotation)
    args = get_args(annotation)
    return (get_origin(annotation) in (tuple, list) and bool(args)
            and (args[0] is str or get_origin(args[0]) is Literal))


def check_fields(config: Any, *pairs: Pair, **specs: Any) -> None:
    """Check a dataclass instance's fields in place (its ``__post_init__`` calls this).

    A field named in ``specs``, or declared by :func:`declare_fields` on the class, is checked
    against its declaration; every other field whose
    annotation is ``int``, ``float``, ``bool`` or a ``Literal`` (or one of them ``| None``) is
    checked against the declaration the annotation implies, so a bool is never taken for a
    number, nor a string for either.  A tuple of names (``tuple[str, ...]`` or of a
    ``Literal``) may not repeat a name.  ``pairs`` are orderings among fields.
    """
    owner = type(config).__name__
    declared, names, declared_pairs = field_specs(type(config))
    specs, pairs = {**declared, **specs}, (*declared_pairs, *pairs)
    for field in dataclasses.fields(config):
        spec = specs.get(field.name)
        value = getattr(config, field.name)
        if spec is not None:
            object.__setattr__(config, field.name, check(value, spec, field.name, owner))
        elif field.name in names and isinstance(value, (tuple, list)):
            seen = set()
            for item in value:
                if item in seen:
                    raise InvalidParameter(f"{owner}: {field.name} = {tuple(value)!r}: names {item!r} twice "
                                           "(each may be given once)")
                seen.add(item)
    values = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    for pair in pairs:
        pair.check(owner, values)


@functools.cache
def field_hints(cls: type) -> dict[str, Any]:
    """A dataclass's resolved field annotations (``{}`` if one cannot be resolved here).  Worked out once per class."""
    try:
        return get_type_hints(cls, include_extras=True)
    except (NameError, TypeError):  # an annotation this module cannot resolve: only the declared fields
        return {}


def field_kind(cls: type, name: str) -> Any:
    """The type a dataclass field holds, without ``Annotated[…]`` and ``… | None``: ``int`` for ``int | None``."""
    annotation = _unannotated(field_hints(cls).get(name))
    args = [a for a in get_args(annotation) if a is not type(None)]
    return args[0] if get_origin(annotation) in (Union, UnionType) and len(args) == 1 else annotation


@functools.cache
def field_specs(cls: type) -> tuple[dict[str, Any], frozenset[str], tuple[Pair, ...]]:
    """A dataclass's field declarations: those of :func:`declare_fields`, else the ones its annotations imply;
    the fields that are tuples of names; and its declared pairs.  Worked out once per class."""
    declared, pairs = getattr(cls, "__declared_fields__", ({}, ()))
    hints = field_hints(cls)
    specs: dict[str, Any] = {}
    for field in dataclasses.fields(cls):
        spec = declared.get(field.name, _field_spec(hints.get(field.name)))
        if spec is not None:
            specs[field.name] = spec
    names = frozenset(f.name for f in dataclasses.fields(cls) if f.name not in specs and _is_name_tuple(hints.get(f.name)))
    return specs, names, tuple(pairs)


def check_folder(value: Any, name: str, owner: str = "", *, exists: bool) -> Path:
    """``value`` as a ``Path`` if it names a folder: an existing one (``exists``), or one that can be made (it is
    not empty, and neither it nor any folder above it is a file).  Refusals name ``owner`` and ``name``."""
    where = f"{owner}: " if owner else ""
    if not isinstance(value, (str, os.PathLike)):
        raise ParameterTypeError(f"{where}{name} = {value!r}: must be a folder's path (got {type(value).__name__})")
    if not os.fspath(value).strip():
        raise InvalidParameter(f"{where}{name} is empty: must be a folder's path")
    path = Path(value)
    if exists and not path.is_dir():
        raise InvalidParameter(f"{where}{name} = {os.fspath(value)!r}: "
                               f"{'is a file, not a folder' if path.exists() else 'no such folder'}")
    for part in (path, *path.parents):
        if part.exists() and not part.is_dir():
            raise InvalidParameter(f"{where}{name} = {os.fspath(value)!r}: {os.fspath(part)!r} is a file, not a folder")
    return path


def check_options(options: Any, allowed: tuple[str, ...], owner: str) -> dict[str, Any]:
    """``reset``'s ``options`` as a dict: ``None`` is ``{}``; anything but a mapping, or a key not in ``allowed``
    (a misspelt ``"strat"`` would otherwise be ignored), is refused naming ``owner`` and the keys it takes."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ParameterTypeError(f"{owner}: options = {options!r}: must be a dict (got {type(options).__name__})")
    unknown = sorted(set(options) - set(allowed), key=repr)
    if unknown:
        takes = ", ".join(repr(k) for k in allowed) if allowed else "none"
        raise InvalidParameter(f"{owner}: unknown reset option{'s' if len(unknown) > 1 else ''} "
                               f"{', '.join(repr(k) for k in unknown)} (it takes: {takes})")
    return dict(options)
