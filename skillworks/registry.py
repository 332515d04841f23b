"""The one registry of experiments: what the ``skillworks`` command runs and what a sweep file may name.

Each :class:`Experiment` names the function a sweep calls (``run(config, run_dir, ...)``, as
``"module:function"`` or the function itself) and, where the experiment has one, its
``skillworks`` subcommand, which hands its arguments to the ``main(argv)`` of the same
module.  :data:`TOOLS` are the subcommands that are not experiments (sweeps, benchmarks,
videos).  :func:`commands` is what the ``skillworks`` command lists; :data:`EXPERIMENTS`
is what a sweep's ``example`` may name besides an explicit ``"package.module:function"``.
Nothing here imports an experiment: a module is imported when its command or sweep runs.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["Experiment", "EXPERIMENTS", "TOOLS", "commands", "register_experiment", "TARGET", "NAME"]

TARGET = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*")
"""The explicit form ``"package.module:function"``."""
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]{0,63}")
"""An experiment's name: 1-64 characters of ``A-Z a-z 0-9 _ . + -``, starting with a letter or digit."""


@dataclass(frozen=True)
class Experiment:
    """One registered experiment: the function a sweep calls and, optionally, its subcommand and help line."""

    run: str | Callable[..., dict]
    """``"module:function"`` (imported when used) or the function, called as ``run(config, run_dir, ...)``."""
    command: str | None = None
    """The ``skillworks`` subcommand running ``main(argv)`` of the run's module; ``None``: sweeps only."""
    help: str = ""
    """The subcommand's one-line help."""

    def __post_init__(self) -> None:
        if not (callable(self.run) or (isinstance(self.run, str) and TARGET.fullmatch(self.run))):
            raise ValueError(f"an experiment's run must be a callable or 'module:function', got {self.run!r}")
        if self.command is not None and not isinstance(self.run, str):
            raise ValueError("an experiment with a command names its run as 'module:function'")

    @property
    def module(self) -> str:
        """The module holding the run function (and ``main(argv)`` where there is a command)."""
        return self.run.partition(":")[0] if isinstance(self.run, str) else self.run.__module__


EXPERIMENTS: dict[str, Experiment] = {
    "hallway": Experiment("skillworks.tasks.hallway.experiment:run", "hallway",
                          "four-room hallway options: planning and SMDP Q-learning curves (--world continuous: physics)"),
    "hallway_continuous": Experiment("skillworks.tasks.hallway.continuous:run"),
    "kitchen": Experiment("skillworks.tasks.kitchen.experiment:run", "kitchen",
                          "kitchen world: learned skills composed by options"),
    "option_learning": Experiment("skillworks.experiments.option_learning:run", "option-learning",
                                  "intra-option Q-learning, discovered options, interruption"),
    "option_critic": Experiment("skillworks.experiments.option_critic:run", "option-critic",
                                "option-critic transfer in the four rooms: 4 and 8 options vs actor-critic and SARSA(0)"),
    "course": Experiment("skillworks.experiments.course:run", "course",
                         "course reproductions: ES and policy gradients on the lecture tasks"),
    "ablations.hallway": Experiment("skillworks.experiments.ablations:hallway"),
    "ablations.prediction": Experiment("skillworks.experiments.ablations:prediction"),
    "ablations.kitchen": Experiment("skillworks.experiments.ablations:kitchen"),
}
"""Every registered experiment, by the name a sweep file gives as ``example``."""

TOOLS: dict[str, tuple[str, str]] = {
    "ablate": ("skillworks.experiments.ablations", "run an ablation sweep (built-in suite or TOML/JSON file); resumable"),
    "bench": ("skillworks.bench", "list or run the benchmarks (benchmarks/bench_*.py of a source checkout)"),
    "render": ("skillworks.render", "write one episode of a world to a GIF"),
}
"""The subcommands that are not experiments: name → (module with ``main(argv)``, help line)."""


def commands() -> dict[str, tuple[str, str]]:
    """Every ``skillworks`` subcommand → (module with ``main(argv)``, help line): the experiments', then :data:`TOOLS`."""
    listed = {e.command: (e.module, e.help) for e in EXPERIMENTS.values() if e.command}
    return listed | TOOLS


def register_experiment(name: str, run: str | Callable[..., dict]) -> Experiment:
    """Register ``run`` (``"module:function"`` or a callable ``run(config, run_dir) -> dict``) as ``name``."""
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise ValueError(f"experiment name {name!r} is not allowed: use 1-64 characters of A-Z a-z 0-9 _ . + -, "
                         "starting with a letter or digit")
    EXPERIMENTS[name] = Experiment(run)
    return EXPERIMENTS[name]
