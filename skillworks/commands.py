"""What every ``skillworks`` command shares: flags from dataclasses, one-line usage errors, ``--version``.

A command's flags are the fields of a dataclass, read by `tyro <https://brentyi.github.io/tyro/>`_
(each field's docstring is its help).  :class:`Command` adds the flags common to the
experiments — ``--out`` (the run folder), ``--quiet`` and ``--no-tensorboard`` — to an experiment's config, whose
own fields give ``--seed``, ``--seeds`` and the rest.

Every way a command line can be wrong — a value that does not convert, an unknown flag, a
choice not offered, a config whose ``__post_init__`` rejects it — becomes a
:class:`UsageError` in :func:`parse`, before anything runs or is written;
:func:`command_main` prints it as one line, ``<prog>: error: <message>``, on stderr and
returns exit status 2.  tyro draws its own errors as boxes on stderr: :func:`parse` captures
them and :func:`tyro_message` reads the message back out of the box.

``--help`` is made from the same field docstrings the docs site renders, through
:data:`HELP_REGISTRY`: their reStructuredText and Markdown markup is removed
(:func:`plain_text`), and a boolean field that defaults to ``True`` — shown as one
``--no-X`` flag — gets a help that says what that flag turns off (:func:`negated_help`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import inspect
import io
import re
import sys
import threading
from pathlib import Path
from typing import Annotated, Any, Generic, TypeVar
from collections.abc import Callable

import tyro
from tyro.constructors import ConstructorRegistry, StructConstructorSpec, StructTypeInfo

from worlds.validation import (InvalidParameter, check, check_fields, check_folder, field_kind, integer, max_workers,
                               real)

from .runs import TENSORBOARD_MISSING, RunFolder, RunFolderError, default_run_dir

__all__ = ["UsageError", "Command", "check_ranges", "check_workers", "check_seed", "version_line", "tyro_message",
           "parse", "out_folder", "command_main", "experiment_main", "doc_summary", "plain_text", "negated_help",
           "HELP_REGISTRY"]

T = TypeVar("T")

TYRO_CONFIG = (tyro.conf.FlagCreatePairsOff,)
"""Booleans become one flag each: ``--quiet`` for a default ``False``, ``--no-gif`` for a default ``True``."""

_ROLE = re.compile(r":(?:[\w-]+:)?[\w-]+:`(~?)([^`<]*?)\s*(?:<([^`>]*)>)?`")
_LINK = re.compile(r"`([^`<]+?)\s*<[^`>]+>`_{1,2}|\[([^\]]+)\]\([^)]+\)")
_LITERAL = re.compile(r"``(.+?)``|(?<![\w`])`([^`]+)`(?![\w`])")
_EMPHASIS = re.compile(r"(?<![\w*])\*{1,2}([^*\s][^*]*?)\*{1,2}(?![\w*])")


def plain_text(text: str) -> str:
    """``text`` without reStructuredText or Markdown markup, for a terminal.

    Roles become their target (``:class:`~pkg.mod.Name``` → ``Name``, ``:mod:`pkg.mod``` →
    ``pkg.mod``, a titled ``:func:`title <pkg.f>``` → ``title``); hyperlinks become their text;
    ````literal```` and ```literal``` lose their backticks; ``*emphasis*`` and
    ``**strong**`` their stars.
    """
    def role(m: re.Match) -> str:
        title, target = m.group(2), m.group(3)
        if target is not None and title:
            return title
        name = target or title
        return name.rsplit(".", 1)[-1] if m.group(1) else name

    text = _ROLE.sub(role, text)
    text = _LINK.sub(lambda m: m.group(1) or m.group(2), text)
    text = _LITERAL.sub(lambda m: m.group(1) or m.group(2), text)
    return _EMPHASIS.sub(r"\1", text)


def negated_help(doc: str | None) -> str:
    """The help of ``--no-X`` for a boolean field ``X`` that defaults to ``True`` and whose docstring is ``doc``.

    ``doc`` says what the field does when it is on, as an imperative ("Write the PNG
    figures."); the flag turns that off: "Turn off (on by default): write the PNG figures."
    """
    doc = plain_text(doc or "").strip()
    first, _, rest = doc.partition(" ")
    if first[1:].islower() or len(first) == 1:   # "Write" → "write"; "TensorBoard", "SMDP", "Q-learning" stay
        first = first.lower()
    return "Turn off (on by default): " + (f"{first} {rest}".strip() if doc else "this setting.")


HELP_REGISTRY = ConstructorRegistry()
"""tyro's rules for every ``skillworks`` command: dataclass fields as tyro reads them, with help for a terminal."""
_IN_HELP_RULE = threading.local()


@HELP_REGISTRY.struct_rule
def _terminal_help(info: StructTypeInfo) -> StructConstructorSpec | Any | None:
    """tyro's own construction of a struct (asked for again below this rule), with each field's help
    passed through :func:`plain_text`, or :func:`negated_help` for a ``--no-X`` flag (its
    ``(default: True)`` hint dropped: the help says it)."""
    if getattr(_IN_HELP_RULE, "active", False):
        return None
    _IN_HELP_RULE.active = True
    try:
        spec = ConstructorRegistry.get_struct_spec(info)
    finally:
        _IN_HELP_RULE.active = False
    if not isinstance(spec, StructConstructorSpec):
        return spec
    fields = []
    for field in spec.fields:
        doc = field.helptext() if callable(field.helptext) else field.helptext
        if doc is not None:   # the docstring's paragraphs, each on one line (the terminal wraps them)
            doc = "\n\n".join(" ".join(p.split()) for p in inspect.cleandoc(doc).split("\n\n"))
        if field.type is bool and field.default is True:
            field = dataclasses.replace(field, type=Annotated[bool, tyro.conf.arg(help_behavior_hint="")],
                                        helptext=negated_help(doc))
        elif doc is not None:
            field = dataclasses.replace(field, helptext=plain_text(doc))
        fields.append(field)
    return dataclasses.replace(spec, fields=tuple(fields))


class UsageError(Exception):
    """A command line that cannot run (its message is one line, without the program name)."""


@dataclasses.dataclass
class Command(Generic[T]):
    """An experiment's command line: its config's fields, then the flags every experiment has."""

    config: Annotated[T, tyro.conf.arg(name="")]
    out: Annotated[Path | None, tyro.conf.arg(metavar="DIR")] = None
    """Run folder (default runs/<command>-<time>); an existing one resumes the run it holds."""
    quiet: bool = False
    """No progress bars."""
    tensorboard: bool = True
    """Write TensorBoard scalars into the run folder (needs the tensorboard package)."""


def check_ranges(config: Any, positive: tuple[str, ...] = (), non_negative: tuple[str, ...] = (),
                 probabilities: tuple[str, ...] = (), discounts: tuple[str, ...] = ()) -> None:
    """The checks every experiment config makes in ``__post_init__``, through
    :func:`worlds.validation.check_fields`: the fields named are ``≥ 1`` (``positive``), ``≥ 0``
    (``non_negative``), in ``[0, 1]`` (``probabilities``) or in ``(0, 1]`` (``discounts``), as an
    integer or a finite real number by the field's annotation; a ``seed`` is an integer ≥ 0;
    ``workers`` is at most this machine's cores; every other ``int``, ``float``, ``bool`` or
    ``Literal`` field has its annotated type (never a bool for a number), and a tuple of names
    names each once.  A refusal is a ``ValueError`` naming the field, the value and what is allowed."""
    def number(name: str, **bounds: float) -> Any:
        return integer(**bounds) if field_kind(type(config), name) is int else real(**bounds)

    specs: dict[str, Any] = {}
    for names, bounds in ((positive, {"ge": 1}), (non_negative, {"ge": 0}), (probabilities, {"ge": 0, "le": 1}),
                          (discounts, {"gt": 0, "le": 1})):
        specs.update({name: number(name, **bounds) for name in names})
    if hasattr(config, "seed"):
        specs["seed"] = integer(ge=0)
    if hasattr(config, "workers"):
        check_workers(config.workers, type(config).__name__)
    check_fields(config, **specs)
    if getattr(config, "skills_from", None) is not None:
        check_folder(config.skills_from, "skills_from", type(config).__name__, exists=True)


def check_workers(workers: Any, owner: str = "") -> int:
    """``workers`` if it is an integer from 1 to this machine's cores (:func:`worlds.validation.max_workers`),
    else a ``ValueError`` that gives the number of cores: more processes than cores only slow a run down, and
    thousands of them stall the machine."""
    workers = check(workers, integer(ge=1), "workers", owner)
    cores = max_workers()
    if workers > cores:
        raise InvalidParameter(f"{owner + ': ' if owner else ''}workers = {workers}: this machine has {cores} "
                               f"core{'s' if cores > 1 else ''}; at most {cores} workers")
    return workers


def check_seed_value(seed: Any) -> int:
    """``seed`` as an ``int`` if it is an integer ≥ 0 (never a bool), else ``ValueError``."""
    return check(seed, integer(ge=0), "seed")


def check_seed(config: Any, names: tuple[str, ...] = ("seed",)) -> None:
    """A ``ValueError`` naming the first of ``names`` (present on ``config``) that is not an integer ≥ 0."""
    for name in names:
        if hasattr(config, name):
            check(getattr(config, name), integer(ge=0), name, type(config).__name__)


def version_line() -> str:
    """``skillworks <version>``: the installed distribution's version, :data:`skillworks.__version__`."""
    from . import __version__

    return f"skillworks {__version__}"


_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _items(text: str) -> list[tuple[str, str]]:
    """tyro's printout as ``("title" | "rule" | "text", line)`` items, whichever way it drew its box.

    With a UTF-8 stdout tyro draws ``╭─ title ─╮``, ``│ line │`` and ``─`` rules; otherwise a
    title line, ``-`` rules and indented lines.
    """
    items = []
    for raw in _ANSI.sub("", text).splitlines():
        line = raw.strip()
        if line.startswith("╭"):
            items.append(("title", line.strip("╭╮─ ")))
            continue
        line = line.strip("│").strip()
        if not line or line.startswith("╰"):
            continue
        items.append(("rule", "") if set(line) <= set("─━-") else ("text", line))
    if len(items) > 1 and items[0][0] == "text" and items[1][0] == "rule":
        items[:2] = [("title", items[0][1])]
    return items


def tyro_message(text: str) -> str:
    """One line from what tyro printed for a rejected command line (its box, or plain text).

    The message is the first section under the title (its lines joined: the box wraps long
    ones), with ``Error parsing --flag:`` shortened to ``--flag:``; a "Perhaps you meant"
    section adds the first flag it suggests.  Without a section, the title or the first
    line; with nothing at all, a generic message.
    """
    items = _items(text)
    title = next((line for kind, line in items if kind == "title"), "")
    sections: list[list[str]] = [[]]
    for kind, line in items:
        if kind == "rule":
            sections.append([])
        elif kind == "text":
            sections[-1].append(line)
    message = " ".join(sections[0])
    if not message:
        return title or "invalid command line"
    message = re.sub(r"^Error parsing (-\S+):", r"\1:", message)
    message = re.sub(r"^Error parsing [^:\s]+: ", "", message)
    for section in sections[1:]:
        if section and section[0].startswith("Perhaps you meant") and len(section) > 1:
            message += f" (did you mean {section[1].split()[0]}?)"
            break
    return " ".join(message.split())


def parse(cls: type[T], argv: list[str], prog: str, description: str | None = None) -> T:
    """``cls`` from ``argv`` through tyro; anything wrong raises :class:`UsageError` (one line).

    ``--help`` prints the help to stdout and raises ``SystemExit(0)`` as usual.  A
    ``ValueError`` while the dataclasses are built (their ``__post_init__`` checks) is a
    usage error too.
    """
    for flag, value in [*zip(argv, argv[1:]), *(a.split("=", 1) for a in argv if a.startswith("--") and "=" in a)]:
        if flag.startswith("--") and value == "":
            raise UsageError(f"{flag} is empty")
    captured = io.StringIO()
    try:
        with contextlib.redirect_stderr(captured):
            return tyro.cli(cls, args=argv, prog=prog, description=description, config=TYRO_CONFIG,
                            registry=HELP_REGISTRY)
    except SystemExit as e:
        if e.code in (0, None):
            raise
        raise UsageError(tyro_message(captured.getvalue())) from None
    except ValueError as e:
        raise UsageError(" ".join(str(e).split())) from None


def out_folder(out: Path | None, command: str) -> Path:
    """A command's run folder: ``out`` (``--out``), or ``runs/<command>-<time>``; a :class:`UsageError`, before
    anything is written, if it is a file or lies under one (:func:`worlds.validation.check_folder`)."""
    try:
        return check_folder(out if out is not None else default_run_dir(command), "--out", exists=False)
    except ValueError as e:
        raise UsageError(str(e)) from None


def command_main(prog: str, body: Callable[[list[str]], int], argv: list[str] | None = None) -> int:
    """Run ``body(argv)``: ``--version`` prints :func:`version_line`; a :class:`UsageError` is one line, status 2."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--version" in argv[: argv.index("--") if "--" in argv else len(argv)]:
        print(version_line())
        return 0
    from .processes import Terminated

    try:
        return body(argv)
    except UsageError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except Terminated as e:  # SIGTERM: workers stopped, what was written is kept; re-running resumes
        print(f"{prog}: terminated by signal {e.signum}; run it again with the same --out to resume",
              file=sys.stderr)
        return 128 + e.signum


def experiment_main(command: str, cls: type[Command], run: Callable[..., dict[str, Any]],
                    argv: list[str] | None = None, description: str | None = None) -> int:
    """``skillworks <command>``: parse ``cls``, then ``run(config, out, progress=not quiet, tensorboard=...)``.

    ``run`` returns its summary with ``run_dir`` and ``seconds``; its ``summary.md`` is
    printed, then the run folder (and, when TensorBoard was asked for but not written, why:
    the folder's ``log.txt``).  An ``--out`` that holds another config's run is a usage
    error (nothing in it is touched).
    """
    prog = f"skillworks {command}"

    def body(argv: list[str]) -> int:
        args = parse(cls, argv, prog, description)
        out = out_folder(args.out, command)
        try:
            summary = run(args.config, out, progress=not args.quiet, tensorboard=args.tensorboard)
        except RunFolderError as e:
            raise UsageError(str(e)) from None
        run_dir = Path(summary["run_dir"])
        print((run_dir / "summary.md").read_text(encoding="utf-8"))
        print(f"run folder: {run_dir}  ({summary['seconds']:.1f} s)")
        if args.tensorboard:
            note = run_dir / RunFolder.LOG
            if note.exists() and TENSORBOARD_MISSING in note.read_text(encoding="utf-8"):
                print(TENSORBOARD_MISSING)
            else:
                print(f"TensorBoard: tensorboard --logdir {run_dir}")
        return 0

    return command_main(prog, body, argv)


def doc_summary(doc: str | None) -> str:
    """The first paragraph of a docstring as plain text (:func:`plain_text`), for a command's ``--help``."""
    return plain_text(inspect.cleandoc(doc or "").split("\n\n")[0])
