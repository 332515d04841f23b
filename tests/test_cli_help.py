"""Every command's ``--help`` tells the truth in plain text.

Walked: every ``skillworks`` command, ``skillworks hallway --world continuous`` (its own
flags) and ``python -m skillworks.sweep``.  Two points are checked on each help:

* no reStructuredText or Markdown markup reaches the terminal (the docstrings keep theirs
  for the docs site; the command line strips it);
* every ``--no-X`` flag says what it turns off, and really turns off a field ``X`` that is on
  by default (parsed with and without the flag).
"""

from __future__ import annotations

import dataclasses
import re

import pytest

from skillworks import bench, cli, render
from skillworks.commands import negated_help, parse, plain_text
from skillworks.experiments import ablations, course, option_critic
from skillworks.tasks.hallway import experiment as hallway
from skillworks.tasks.hallway import continuous as hallway_continuous
from skillworks.tasks.kitchen import experiment as kitchen
from skillworks.experiments import option_learning
from skillworks.sweep import cli as sweep_cli

HELPS = {   # argv of the help → (the dataclass it is made from, the function that prints it)
    "hallway": (hallway.HallwayCommand, cli.main),
    "hallway --world continuous": (hallway_continuous.ContinuousCommand, cli.main),
    "kitchen": (kitchen.KitchenCommand, cli.main),
    "option-learning": (option_learning.OptionLearningCommand, cli.main),
    "option-critic": (option_critic.TransferCommand, cli.main),
    "course": (course.CourseCommand, cli.main),
    "ablate": (ablations.AblateArgs, cli.main),
    "bench": (bench.BenchArgs, cli.main),
    "render": (render.RenderArgs, cli.main),
    "python -m skillworks.sweep": (sweep_cli.SweepArgs, sweep_cli.main),
}
MARKUP = re.compile(r"`|:[a-z]+:`|\*\*|(?<![\w*])\*[A-Za-z][^*\n]*\*(?![\w*])|\]\(")
NEGATIONS = ("no ", "not ", "do not", "don't", "skip", "disable", "without", "turn off")


def test_every_command_is_walked():
    assert {argv.split()[0] for argv in HELPS if not argv.startswith("python")} == set(cli.COMMANDS)


def help_text(argv: str, capsys, monkeypatch) -> str:
    monkeypatch.setenv("COLUMNS", "200")     # tyro wraps to the terminal: wide, so a flag's help stays on its line
    words = argv.split()
    _, main = HELPS[argv]
    with pytest.raises(SystemExit) as exit_:
        main((words[3:] if words[0] == "python" else words) + ["--help"])
    assert exit_.value.code == 0
    return capsys.readouterr().out


def flag_helps(text: str) -> dict[str, str]:
    """``{flag: help}`` of a tyro help: an entry starts at a line beginning with ``-``, the help after two spaces."""
    entries: dict[str, str] = {}
    flag = None
    for raw in text.splitlines():
        line = raw.strip().strip("│").strip()
        if line.startswith("-"):
            names, _, rest = line.partition("  ")
            flag = names.split()[0].rstrip(",")
            entries[flag] = rest.strip()
        elif flag is not None and line and not line.startswith(("╭", "╰", "─")):
            entries[flag] = f"{entries[flag]} {line}".strip()
        elif line.startswith(("╭", "╰")):
            flag = None
    return entries


def field_path(obj, name: str) -> list[str]:
    """Attribute path of the field ``name`` in the parsed command ``obj`` (``["config", "plots"]`` through a config)."""
    for field in dataclasses.fields(obj):
        if field.name == name:
            return [name]
        inner = getattr(obj, field.name)
        if dataclasses.is_dataclass(inner):
            path = field_path(inner, name)
            if path:
                return [field.name, *path]
    return []


def value(obj, path: list[str]):
    for name in path:
        obj = getattr(obj, name)
    return obj


@pytest.mark.parametrize("argv", list(HELPS))
def test_help_has_no_markup(argv, capsys, monkeypatch):
    text = help_text(argv, capsys, monkeypatch)
    found = [line.strip() for line in text.splitlines() if MARKUP.search(line)]
    assert not found, f"markup in `{argv} --help`: {found}"


@pytest.mark.parametrize("argv", list(HELPS))
def test_every_no_flag_says_what_it_turns_off_and_turns_it_off(argv, capsys, monkeypatch):
    cls, _ = HELPS[argv]
    words = argv.split()
    prefix = words[1:] if words[0] == "hallway" else []      # --world continuous picks the config
    helps = flag_helps(help_text(argv, capsys, monkeypatch))
    negated = {flag: text for flag, text in helps.items() if flag.startswith("--no-")}
    for flag, text in negated.items():
        assert text.startswith("Turn off (on by default): "), f"{argv}: {flag} says {text!r}"
        assert "(default: True)" not in text and "(default: False)" not in text, f"{argv}: {flag}: {text!r}"
        name = flag[len("--no-"):].replace("-", "_")
        prog = f"skillworks {words[0]}"
        default = parse(cls, prefix, prog)
        path = field_path(default, name)
        assert path, f"{argv}: {flag} matches no field {name}"
        assert value(default, path) is True
        assert value(parse(cls, prefix + [flag], prog), path) is False
        described = text[len("Turn off (on by default): "):].lower()
        assert not described.startswith(NEGATIONS), f"{argv}: {flag} is a double negative: {text!r}"
    positive = {flag for flag in helps if flag.startswith("--") and f"--no-{flag[2:]}" in helps}
    assert not positive, f"{argv}: both --X and --no-X: {positive}"


def test_hallway_help_names_its_switches_plainly(capsys, monkeypatch):
    helps = flag_helps(help_text("hallway", capsys, monkeypatch))
    assert helps["--no-plots"] == "Turn off (on by default): write the PNG figures."
    assert helps["--quiet"] == "No progress bars. (default: False)"
    assert "(options.batched_learners)" in helps["--no-vectorised"]


@pytest.mark.parametrize("text, plain", [
    (":class:`~options.env.OptionsEnv`", "OptionsEnv"),
    (":mod:`options.batched_learners`", "options.batched_learners"),
    (":py:meth:`Learner.learn`", "Learner.learn"),
    (":func:`the loop <options.smdp.run_decisions>`", "the loop"),
    ("``False``: one run per seed", "False: one run per seed"),
    ("a `literal` here", "a literal here"),
    ("`tyro <https://brentyi.github.io/tyro/>`_ reads it", "tyro reads it"),
    ("see [the guide](docs/howto/ablation.md)", "see the guide"),
    ("*emphasis* and **strong**", "emphasis and strong"),
    ("2*3*4 and x_i * y_i stay", "2*3*4 and x_i * y_i stay"),
    ("runs/<command>-<time>", "runs/<command>-<time>"),
])
def test_plain_text_removes_markup_and_nothing_else(text, plain):
    assert plain_text(text) == plain


@pytest.mark.parametrize("doc, expected", [
    ("Write the PNG figures.", "Turn off (on by default): write the PNG figures."),
    ("TensorBoard scalars.", "Turn off (on by default): TensorBoard scalars."),
    ("Run part (a), planning by SMDP value iteration.",
     "Turn off (on by default): run part (a), planning by SMDP value iteration."),
    ("Use :mod:`options.batched_learners`.", "Turn off (on by default): use options.batched_learners."),
])
def test_negated_help_keeps_acronyms_and_strips_markup(doc, expected):
    assert negated_help(doc) == expected
