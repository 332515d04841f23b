"""Built-in ablation suites, and ``skillworks ablate`` (suite name or sweep file).

A suite is a sweep spec (see :mod:`skillworks.sweep`) kept here by name::

    skillworks ablate --list                     # the suites and what they compare
    skillworks ablate hallway-options            # options vs primitives, 10 seeds, local processes
    skillworks ablate hallway-options --seeds 30 --workers 2
    skillworks ablate hallway-options --print > my.toml   # start a sweep file from a suite (named my-hallway-options)
    skillworks ablate my.toml --backend ray --ray-address auto
    skillworks ablate my.toml --out runs/my --summarize   # plots + summary.md of a partial sweep
    skillworks ablate hallway-options --no-tensorboard    # no TensorBoard events in the cells' run folders

``--print`` of a suite writes its sweep file (through ``tomli_w``) under a fresh name,
``my-<suite>``: the default folder of a sweep is ``runs/ablate-<name>-<time>``, and a folder
holds one spec, so the edited copy never lands in, or is refused by, the suite's folder.
The suites' names are theirs alone: a sweep file named like a built-in suite is refused.
Each cell runs one seed of the sweep (:mod:`skillworks.sweep.spec`: the cell's
``seeds`` field is 1); every cell writes TensorBoard events into its run folder unless
``--no-tensorboard``.

``hallway-options`` and ``hallway-highlevel`` sweep :class:`skillworks.tasks.hallway.experiment.HallwayConfig`
through :func:`hallway`, which runs one seed of the replication's learning part and returns,
per goal, the steps-per-episode curve (``steps_G1``) and its first/final values.
``hallway-estimators`` sweeps :class:`PredictionConfig` through :func:`prediction`: the
shared estimators of :mod:`options.core.values` evaluating one policy over options, scored
against its exact values. ``kitchen-skills`` sweeps :class:`skillworks.tasks.kitchen.experiment.KitchenConfig`
through :func:`kitchen` (greedy evaluation curves of the high level).
"""

from __future__ import annotations

import copy
import dataclasses
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
import tyro

from worlds.validation import declare_fields

from options.core import values
from options.execution import run_option
from options.models import TabularMDP, option_models
from options.option import initiation_mask
from worlds.grid import GridWorld

from ..commands import UsageError, check_seed, command_main, doc_summary, parse
from ..runs import CsvLog, RunFolder, RunFolderError
from ..sweep import SweepConfigError, SweepSpec, load_spec
from ..sweep.cli import SweepArgs, run_spec, with_seeds
from skillworks.tasks.hallway.experiment import GOALS, HallwayConfig, curves, make_options
from skillworks.tasks.hallway.experiment import run as run_hallway

if TYPE_CHECKING:  # the sweep imports the kitchen experiment only when a kitchen sweep runs
    import skillworks.tasks.kitchen.experiment

__all__ = ["SUITES", "PredictionConfig", "AblateArgs", "exact_policy_values", "hallway", "kitchen", "prediction",
           "suite", "copy_name", "main"]


def hallway(config: HallwayConfig, run_dir: str | os.PathLike | None = None, progress: bool = False,
            *, tensorboard: bool = True) -> dict:
    """One sweep cell of the hallway replication: learning only, curves per goal.

    Returns ``steps_<goal>`` (steps per episode, mean over the config's own seeds),
    ``first_steps_<goal>`` (episode 1) and ``final_steps_<goal>`` (mean of the last 10% of
    episodes); with several option sets in one run the keys end in ``_<option set>``.
    """
    run_hallway(config, run_dir, progress=progress, tensorboard=tensorboard)
    per_run = curves(CsvLog(Path(run_dir) / "metrics.csv").rows(), config)
    tail = max(1, config.episodes // 10)
    out: dict[str, Any] = {}
    for goal in config.goals:
        for option_set in config.option_sets:
            curve = per_run[goal, option_set].mean(axis=0)
            suffix = goal if len(config.option_sets) == 1 else f"{goal}_{option_set}"
            out[f"first_steps_{suffix}"] = float(curve[0])
            out[f"final_steps_{suffix}"] = float(curve[-tail:].mean())
            out[f"steps_{suffix}"] = curve
    return out


@declare_fields()
@dataclass
class PredictionConfig:
    """Option-level policy evaluation in the four rooms: MC vs TD(0) vs n-step TD vs TD(λ).

    The policy picks uniformly among the options available in each state; episodes start
    in a uniformly random non-goal cell. After each episode the error is the RMS over
    non-goal states of ``V̂ − V^π``, with ``V^π`` solved exactly from the option models::

        V^π = Σ_o π(o|s) [ r_o(s) + Σ_s' p_o(s, s') V^π(s') ],   V^π(goal) = 0
    """

    estimator: Literal["mc", "td0", "n-step", "td-lambda"] = "td0"
    """Value estimator of :mod:`options.core.values`."""
    alpha: float = 0.1
    """Step size."""
    lam: float = 0.9
    """λ of TD(λ)."""
    n: int = 4
    """n of n-step TD."""
    option_set: Literal["A", "H", "A+H"] = "H"
    """Options the uniform policy picks among."""
    goal: Literal["G1", "G2"] = "G1"
    """Goal cell."""
    gamma: float = 0.9
    """Discount γ."""
    slip: float = 1 / 3
    """Probability that another move replaces the intended one."""
    episodes: int = 300
    """Episodes of evaluation."""
    max_steps: int = 10_000
    """Primitive step limit of an episode."""
    seed: int = 0
    """Seed."""

    def __post_init__(self):
        if self.episodes < 1 or self.max_steps < 1 or self.n < 1:
            raise ValueError("episodes, max_steps and n must be ≥ 1")
        check_seed(self)
        if not (self.alpha > 0 and 0.0 <= self.lam <= 1.0 and 0.0 < self.gamma <= 1.0):
            raise ValueError(f"need alpha > 0, lam ∈ [0, 1], gamma ∈ (0, 1]; got {self.alpha}, {self.lam}, {self.gamma}")


def exact_policy_values(models, terminal: np.ndarray) -> np.ndarray:
    """``V^π`` of the uniform policy over available options, by one linear solve over non-terminal states."""
    init = models.init & ~terminal[None, :]
    pi = init / np.maximum(init.sum(axis=0, keepdims=True), 1)            # π[o, s]
    r = (pi * models.R).sum(axis=0)
    P = np.einsum("os,ost->st", pi, models.M)
    live = np.flatnonzero(~terminal)
    V = np.zeros(len(terminal))
    V[live] = np.linalg.solve(np.eye(len(live)) - P[np.ix_(live, live)], r[live])
    return V


def prediction(config: PredictionConfig, run_dir: str | os.PathLike | None = None, progress: bool = False,
               *, tensorboard: bool = True) -> dict:
    """RMS error of ``V̂`` against the exact ``V^π`` after every episode (curve ``rms_error``)."""
    env = GridWorld(goal=GOALS[config.goal], start=None, slip=config.slip)
    options = make_options(config.option_set, env.n_cells)
    mdp = TabularMDP.from_env(env)
    v_pi = exact_policy_values(option_models(mdp, options, config.gamma), mdp.terminal)
    live = ~mdp.terminal
    table = values.Tabular(env.n_cells)
    estimator = {
        "mc": lambda: values.MonteCarlo(table, first_visit=True, alpha=config.alpha),
        "td0": lambda: values.TD0(table, alpha=config.alpha),
        "n-step": lambda: values.NStepTD(table, n=config.n, alpha=config.alpha),
        "td-lambda": lambda: values.TDLambda(table, lam=config.lam, alpha=config.alpha),
    }[config.estimator]()
    rng = np.random.default_rng(config.seed)
    folder = RunFolder(run_dir, config, tensorboard=tensorboard) if run_dir is not None else None
    errors = np.empty(config.episodes)
    obs, _ = env.reset(seed=config.seed)
    for episode in range(config.episodes):
        if episode:
            obs, _ = env.reset()
        steps = 0
        while True:
            available = np.flatnonzero(initiation_mask(options, obs))
            o = int(available[rng.integers(len(available))])
            t = run_option(env, obs, options[o], config.gamma, rng, action=o,
                           max_steps=config.max_steps - steps).transition
            steps += t.k
            if steps >= config.max_steps and not t.done:
                t = dataclasses.replace(t, truncated=True)
            estimator.update(t)
            if t.done:
                break
            obs = t.next_obs
        errors[episode] = float(np.sqrt(np.mean((estimator.values()[live] - v_pi[live]) ** 2)))
        if folder is not None:
            folder.log(episode=episode, steps=steps, rms_error=errors[episode])
    tail = max(1, config.episodes // 10)
    return {"final_rms_error": float(errors[-tail:].mean()), "rms_error": errors}


def kitchen(config: skillworks.tasks.kitchen.experiment.KitchenConfig, run_dir: str | os.PathLike,
            progress: bool = False, *, tensorboard: bool = True) -> dict:
    """One sweep cell of the kitchen experiment: greedy evaluations of the high level as curves.

    Returns ``cleared`` and ``eval_steps`` (per evaluation, mean over the config's own
    seeds; the x axis is every ``eval_every`` episodes), their final values, the fraction
    cleared before learning, and the primitive steps spent on skills and on the high level.
    """
    from skillworks.tasks.kitchen.experiment import run

    summary = run(config, run_dir, progress=progress, tensorboard=tensorboard)
    rows = CsvLog(Path(run_dir) / "eval.csv").rows()
    episodes = sorted({r["episode"] for r in rows})
    cleared = np.array([np.mean([r["cleared"] for r in rows if r["episode"] == e]) for e in episodes])
    steps = np.array([np.mean([r["steps"] for r in rows if r["episode"] == e]) for e in episodes])
    return {"cleared_final": float(cleared[-1]), "cleared_before": float(cleared[0]),
            "eval_steps_final": float(steps[-1]), "skill_steps": int(summary["skill_steps"]),
            "learn_steps": float(np.mean(summary["learn_steps"])), "cleared": cleared, "eval_steps": steps}


_HALLWAY_BASE = {"workers": 1, "planning": False, "goals": ["G1", "G2"], "episodes": 200}

SUITES: dict[str, dict[str, Any]] = {
    "hallway-options": {
        "description": "hallway options vs primitives (A, H, A+H) with the paper's stochastic moves, "
                       "and A vs H with deterministic moves",
        "example": "skillworks.experiments.ablations:hallway",
        "seeds": 10,
        "base": _HALLWAY_BASE,
        "variants": {
            "A": {"option_sets": ["A"]},
            "H": {"option_sets": ["H"]},
            "A+H": {"option_sets": ["A+H"]},
            "A-deterministic": {"option_sets": ["A"], "slip": 0.0},
            "H-deterministic": {"option_sets": ["H"], "slip": 0.0},
        },
    },
    "hallway-estimators": {
        "description": "Monte Carlo vs TD(0) vs n-step TD vs TD(λ) evaluating the uniform policy over A+H "
                       "(RMS error against the exact option-model values)",
        "example": "skillworks.experiments.ablations:prediction",
        "seeds": 10,
        "base": {"option_set": "A+H", "episodes": 200, "alpha": 0.1},
        "variants": {
            "mc": {"estimator": "mc"},
            "td0": {"estimator": "td0"},
            "n-step": {"estimator": "n-step", "n": 4},
            "td-lambda": {"estimator": "td-lambda", "lam": 0.9},
        },
    },
    "hallway-highlevel": {
        "description": "Q-learning vs SARSA vs policy gradient (REINFORCE, options.gradient) as the high-level "
                       "learner over A+H",
        "example": "skillworks.experiments.ablations:hallway",
        "seeds": 10,
        "base": {**_HALLWAY_BASE, "option_sets": ["A+H"]},
        "variants": {
            "q-learning": {"learner": "q-learning"},
            "sarsa": {"learner": "sarsa"},
            "policy-gradient": {"learner": "policy-gradient"},
        },
    },
    "kitchen-skills": {
        "description": "kitchen: gripper skills (approach/grasp/carry/place) vs pushing skills, "
                       "SMDP Q-learning over the shipped skills' options",
        "example": "skillworks.experiments.ablations:kitchen",
        "seeds": 5,
        "base": {"gif": False, "episodes": 100},
        "variants": {
            "grip": {"mode": "grip"},
            "push": {"mode": "push"},
        },
    },
}


def suite(name: str, seeds: int | None = None) -> SweepSpec:
    """The built-in suite ``name`` as a :class:`SweepSpec` (``seeds`` overrides its seed count)."""
    if name not in SUITES:
        raise SweepConfigError(f"unknown suite {name!r}; built-in suites: {', '.join(SUITES)}")
    data = copy.deepcopy(SUITES[name])
    data.pop("description")
    data["name"] = name
    if seeds is not None:
        data["seeds"] = seeds
    return SweepSpec.from_dict(data, source=f"suite {name}")


def copy_name(name: str) -> str:
    """The name ``--print`` gives a copy of the suite ``name``: ``my-<name>``, never a suite's own."""
    return f"my-{name}"


def _status(name: str) -> str:
    try:
        suite(name).configs()
        return "ready"
    except SweepConfigError as e:
        return f"not runnable yet: {e}"


@declare_fields()
@dataclass
class AblateArgs(SweepArgs):
    """Run an ablation sweep: a built-in suite (--list) or a sweep file; resumable with --out, on local
    processes (default) or on Ray; writes results.csv, plots with 95% bands and summary.md."""

    spec: Annotated[str | None, tyro.conf.Positional, tyro.conf.arg(metavar="SUITE|FILE")] = None
    """A built-in suite (see --list) or a sweep file (.toml or .json)."""
    list_suites: Annotated[bool, tyro.conf.arg(name="list")] = False
    """List the built-in suites and exit."""
    print_toml: Annotated[bool, tyro.conf.arg(name="print")] = False
    """Print the suite (named afresh: my-<suite>) or the file as a TOML sweep file and exit."""


def main(argv: list[str] | None = None) -> int:
    """``skillworks ablate SUITE|FILE [--seeds N] [--seed S] [--list] [--print]`` plus the sweep options."""
    prog = "skillworks ablate"

    def body(argv: list[str]) -> int:
        args = parse(AblateArgs, argv, prog, doc_summary(AblateArgs.__doc__))
        if args.list_suites:
            for name, data in SUITES.items():
                print(f"{name:20s} {data['description']}\n{'':20s} variants: {', '.join(data['variants'])}; "
                      f"{_status(name)}")
            return 0
        if args.spec is None:
            raise UsageError("give a suite name or a sweep file (see --list)")
        try:
            builtin = args.spec in SUITES
            spec = suite(args.spec) if builtin else load_spec(args.spec)
            if not builtin and spec.name in SUITES:
                raise UsageError(f"{args.spec}: name {spec.name!r} is the built-in suite's; give the file its "
                                 f"own name, e.g. name = {copy_name(spec.name)!r}")
            spec = with_seeds(spec, args.seeds, args.seed)
            if args.print_toml:
                header = None
                if builtin:
                    spec = dataclasses.replace(spec, name=copy_name(spec.name))
                    header = (f"sweep file generated from the built-in suite {args.spec!r}; named {spec.name!r} "
                              f"so that its runs never mix with the suite's")
                print(spec.to_toml(header), end="")
                return 0
            return run_spec(spec, args, "ablate")
        except (SweepConfigError, RunFolderError) as e:
            raise UsageError(str(e)) from None

    return command_main(prog, body, argv)


if __name__ == "__main__":
    sys.exit(main())
