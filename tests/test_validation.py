"""Declared parameters (``worlds.validation``): the words, the refusals, the limits page, and a walk over every declaration.

The walk imports every module of the four packages, so that every declaration is registered, and
feeds each declared parameter wrong types, NaN, ±inf, negatives, zeros and huge sizes.  Each input
is either refused, with a ``ValueError`` or ``TypeError`` naming the parameter, exactly when its
declaration refuses it, or accepted and the object works (a world resets and steps).
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import math
import pkgutil
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from worlds.validation import (InvalidParameter, Pair, ParameterTypeError, check, check_folder, choice,
                               declarations, declare, describe, field_specs, flag, integer, limits_table, optional,
                               real)

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("worlds", "options", "skills", "skillworks")


def _import_everything() -> None:
    for name in PACKAGES:
        package = importlib.import_module(name)
        for info in pkgutil.walk_packages(package.__path__, f"{name}."):
            if not info.name.endswith("__main__"):
                importlib.import_module(info.name)


_import_everything()
DECLARED = declarations()


# --------------------------------------------------------------------------- the words and the refusals
@pytest.mark.parametrize("spec, words", [
    (real(), "a finite real number"),
    (real(ge=0, lt=1), "a finite real number in [0, 1)"),
    (real(gt=0, le=1), "a finite real number in (0, 1]"),
    (real(gt=0), "a finite real number > 0"),
    (real(le=2.5), "a finite real number ≤ 2.5"),
    (integer(ge=1), "an integer ≥ 1"),
    (integer(ge=1, le=1 << 20), "an integer in [1, 1048576]"),
    (optional(integer(ge=1)), "an integer ≥ 1 or None"),
    (choice("velocity", "force"), "one of 'force', 'velocity'"),
    (optional(choice("rgb_array")), "one of 'rgb_array' or None"),
    (flag(), "a bool"),
])
def test_describe_gives_the_declared_range_in_words(spec, words):
    assert describe(spec) == words


def test_numpy_scalars_are_the_numbers_they_hold_and_numpy_bools_are_not_numbers():
    value = check(np.int64(3), integer(ge=1), "n")
    assert value == 3 and type(value) is int
    value = check(np.float32(0.25), real(), "x")
    assert value == 0.25 and type(value) is float
    assert check(2, real(), "x") == 2.0 and type(check(2, real(), "x")) is float
    assert check(np.bool_(True), flag(), "b") is True
    with pytest.raises(ParameterTypeError, match=r"^n = True: must be an integer ≥ 1 \(got bool\)$"):
        check(np.bool_(True), integer(ge=1), "n")


@pytest.mark.parametrize("value, error, message", [
    ("0.5", ParameterTypeError, "W: p = '0.5': must be a finite real number in [0, 1) (got str)"),
    (True, ParameterTypeError, "W: p = True: must be a finite real number in [0, 1) (got bool)"),
    (None, ParameterTypeError, "W: p = None: must be a finite real number in [0, 1) (got NoneType)"),
    (float("nan"), InvalidParameter, "W: p = nan: must be a finite real number in [0, 1)"),
    (float("inf"), InvalidParameter, "W: p = inf: must be a finite real number in [0, 1)"),
    (1.0, InvalidParameter, "W: p = 1.0: must be a finite real number in [0, 1)"),
    (-0.5, InvalidParameter, "W: p = -0.5: must be a finite real number in [0, 1)"),
])
def test_a_refusal_names_owner_parameter_value_and_range(value, error, message):
    with pytest.raises(error) as e:
        check(value, real(ge=0, lt=1), "p", "W")
    assert str(e.value) == message
    assert isinstance(e.value, ValueError)                    # the library's one rule: a bad setting is a ValueError
    assert isinstance(e.value, TypeError) is (error is ParameterTypeError)


def test_declare_checks_defaults_too_passes_checked_values_and_refuses_a_declaration_of_no_parameter():
    @declare(Pair("low", "high"), x=real(gt=0), low=integer(), high=integer())
    def f(x=1, low=0, high=5):
        return x, low, high

    assert f() == (1.0, 0, 5) and type(f()[0]) is float
    with pytest.raises(InvalidParameter, match=r"^test_validation.f: low = 6 and high = 5: must be low ≤ high$"):
        f(low=6)
    with pytest.raises(TypeError, match=r"declare: .*<lambda> has no parameter 'y'"):
        declare(y=real())(lambda x: x)


def test_a_folder_is_refused_when_empty_a_file_or_under_a_file(tmp_path):
    (tmp_path / "file").write_text("x")
    assert check_folder(tmp_path / "new" / "run", "out", exists=False) == tmp_path / "new" / "run"
    for path, message in (("", "out is empty"), ("  ", "out is empty"), (tmp_path / "file", "is a file, not a folder"),
                          (tmp_path / "file" / "run", "is a file, not a folder")):
        with pytest.raises(InvalidParameter, match=message):
            check_folder(path, "out", exists=False)
    with pytest.raises(InvalidParameter, match="no such folder"):
        check_folder(tmp_path / "missing", "skills_from", exists=True)
    with pytest.raises(ParameterTypeError, match="must be a folder's path"):
        check_folder(3, "out", exists=False)


# --------------------------------------------------------------------------- the examples that were accepted before
def test_the_inputs_that_were_silently_accepted_are_refused(tmp_path):
    from options.core import checkpoint
    from worlds.grid import GridWorld
    from worlds.layout_gen import RoomGridSpec

    with pytest.raises(TypeError, match=r"GridWorld: slip = '0.5': must be a finite real number in \[0, 1\)"):
        GridWorld(slip="0.5")
    with pytest.raises(TypeError, match=r"GridWorld: goal_reward = True: must be a finite real number \(got bool\)"):
        GridWorld(goal_reward=True)
    path = checkpoint.save(tmp_path / "c", "test", 1, {"a": 1}, {"x": np.zeros(3)})
    assert checkpoint.load(path)[0]["config"]["a"] == 1                     # the file loads ...
    with pytest.raises(ValueError, match="max_ratio = nan: must be a finite real number ≥ 1"):
        checkpoint.load(path, max_ratio=float("nan"))             # ... but NaN would have turned a check off
    with pytest.raises(ValueError, match="checkpoint.limits: max_ratio = nan"), checkpoint.limits(max_ratio=math.nan):
        pass
    with pytest.raises(ValueError, match="min_size = 5 and max_size = 3: must be min_size ≤ max_size"):
        RoomGridSpec(min_size=5, max_size=3)


@pytest.mark.parametrize("build, message", [
    ("BatchedGridWorld(n_envs=10**12)", r"n_envs = 1000000000000: must be an integer in \[1, 1048576\]"),
    ("FourRoomsEnv(substeps=10**9)", r"substeps = 1000000000: must be an integer in \[1, 1000\]"),
    ("RoomGridSpec(rows=4096, cols=4096)", "cells: must be at most 16,777,216"),
    ("stats.interval(np.ones((5, 2)), reps=10**9)", r"reps = 1000000000: must be an integer in \[1, 1000000\]"),
    ("stats.interval(np.ones((10**4, 10**3)), reps=10**5)", "resampled values: must be at most"),
    ("QLearning(n_states=10**8, n_actions=8)", "a table of 100,000,000 × 8 = 800,000,000 entries"),
])
def test_huge_sizes_are_refused_before_anything_is_allocated(build, message):
    from options.learners import QLearning  # noqa: F401  (named in the parametrisation)
    from skillworks import stats  # noqa: F401
    from worlds.batched_grid import BatchedGridWorld  # noqa: F401
    from worlds.four_rooms import FourRoomsEnv  # noqa: F401
    from worlds.layout_gen import RoomGridSpec  # noqa: F401

    with pytest.raises(InvalidParameter, match=message):
        eval(build)


@pytest.mark.parametrize("world", ["GridFourRooms-v0", "FourRooms-v0", "Kitchen-v0", "KitchenOrder-v0", "Particle-v0",
                                   "Pendulum-v0", "CartPoleSwingUp-v0"])
def test_every_world_refuses_reset_options_it_does_not_take(world):
    import gymnasium as gym

    env = gym.make(f"worlds/{world}").unwrapped
    env.reset(seed=0, options=None)
    env.reset(seed=0, options={})
    with pytest.raises(InvalidParameter, match=r"\.reset: unknown reset option 'strat' \(it takes: "):
        env.reset(seed=0, options={"strat": (1, 1)})
    with pytest.raises(ParameterTypeError, match=r"\.reset: options = 'start': must be a dict"):
        env.reset(seed=0, options="start")
    env.close()


# --------------------------------------------------------------------------- the limits page
BEGIN, END = "<!-- declared parameters: begin -->", "<!-- declared parameters: end -->"


def test_the_limits_page_holds_the_declarations_table():
    """docs/limits.md's table is :func:`limits_table` (regenerate it with ``python docs/make_limits.py``)."""
    page = (ROOT / "docs" / "limits.md").read_text(encoding="utf-8")
    assert BEGIN in page and END in page
    table = page.split(BEGIN, 1)[1].split(END, 1)[0].strip()
    assert table == limits_table().strip(), "run python docs/make_limits.py"


# --------------------------------------------------------------------------- every declaration, walked
def _minimal_arguments(tmp: Path) -> dict[str, dict]:
    """What each declared callable needs besides the parameter under test (everything else is a default)."""
    from options.core import checkpoint
    from options.models import primitive_options
    from skills.policies import StableLinearPolicy
    from skillworks.sweep import SweepSpec
    from worlds.grid import GridWorld
    from worlds.kitchen import KITCHEN

    grid = GridWorld()
    scores = np.arange(6.0).reshape(3, 2)
    return {
        "worlds.batched_grid.BatchedGridWorld.__init__": {"n_envs": 2},
        "worlds.grid_model.outcome_table": {"next_state": grid.next_state, "terminal": grid.terminal,
                                            "slip": 0.1, "dynamics": "sutton1999"},
        "worlds.layout_gen.random_layout": {"seed": 0},
        "worlds.kitchen_tasks.KitchenTask": {"n_dishes": 3, "difficulty": 0, "rank": (2, 0, 1)},
        "worlds.kitchen_tasks.make_task": {"n_dishes": 3, "difficulty": 0, "seed": 0},
        "worlds.layout_gen.random_layouts": {"n": 1},
        "options.core.checkpoint.load": {"path": checkpoint.save(tmp / "c", "t", 1, {})},
        "skills.optimizers.LectureES.__init__": {"x0": np.zeros(2)},
        "skills.optimizers.CEM.__init__": {"x0": np.zeros(2)},
        "skills.optimizers.OnePlusOneES.__init__": {"x0": np.zeros(2)},
        "skills.policies.MLPPolicy.__init__": {"obs_dim": 2, "n_actions": 2},
        "skills.policies.GaussianPolicy.__init__": {"obs_dim": 2, "act_dim": 1},
        "skills.dynamics.TransitionBuffer.__init__": {"state_dim": 2, "action_dim": 1},
        "skills.ddpg.ReplayBuffer.__init__": {"capacity": 8, "obs_dim": 2, "act_dim": 1},
        "skills.dmp.DMP.__init__": {"n_dims": 2},
        "options.env.OptionsEnv.__init__": {"env": grid, "options": primitive_options(grid.n_cells, 4)},
        "options.intra.RandomBehaviour.__init__": {"n_actions": 4},
        "options.intra.IntraOptionQLearning.__init__": {"options": primitive_options(grid.n_cells, 4), "n_actions": 4},
        "options.intra.IntraOptionModelLearner.__init__": {"options": primitive_options(grid.n_cells, 4),
                                                          "n_actions": 4},
        "options.intra.SMDPModelLearner.__init__": {"n_states": 3, "n_options": 2},
        "skills.policies.LinearPolicy.__init__": {"obs_dim": 2, "act_dim": 1},
        "skills.critics.TorchCritic.__init__": {"obs_dim": 2},
        "skills.gps.DistilledPolicy.__init__": {"obs_dim": 2, "act_dim": 1, "u_min": -1.0, "u_max": 1.0},
        "skills.optimizers.CMAES.__init__": {"x0": np.zeros(2)},
        "skills.optimizers.FiniteDifference.__init__": {"x0": np.zeros(2)},
        "skills.reps.REPS.__init__": {"x0": np.zeros(2)},
        "skills.velocity.VelocityCommand.__init__": {"skill": StableLinearPolicy()},
        "skills.tracking.PointMass": {"dt": 0.1},
        "options.interruption.InterruptionRule.__init__": {"q": np.zeros((grid.n_cells, 4)),
                                                           "options": primitive_options(grid.n_cells, 4)},
        "options.gradient.SoftmaxOptionPolicy.__init__": {"n_options": 2, "n_states": 3},
        "options.abstraction.RBFFeatures.__init__": {"layout": grid.layout},
        "options.core.representations.Tabular.__init__": {"n_states": 3},
        "options.core.representations.Linear.__init__": {"features": lambda obs: np.ones(2), "n_features": 2},
        "skillworks.tasks.kitchen.rank_posterior.RankPosterior.__init__": {
            "n_dishes": 3, "option_names": [f"{k} block {i}" for i in range(3) for k in ("approach", "grasp", "carry",
                                                                                         "place")]},
        "skillworks.tasks.kitchen.routing.Router.__init__": {"layout": KITCHEN},
        "skillworks.tasks.kitchen.skills.KitchenSkill.__init__": {"block": 0, "n_blocks": 3, "gripper": True,
                                                                  "layout": str(KITCHEN)},
        "skillworks.tasks.pusht.planner.PushModel.__init__": {"n_pushes": 4},
        "skillworks.sweep.backends.LocalBackend.__init__": {"workers": 1},
        "skillworks.sweep.runner.Sweep.__init__": {"spec": SweepSpec.from_dict({"example": "hallway", "seeds": 1,
                                                                                "variants": {"a": {}}}),
                                                   "out": tmp / "sweep"},
        "skillworks.stats.interval": {"scores": scores, "reps": 20},
        "skillworks.stats.intervals": {"score_dict": {"a": scores}, "reps": 20},
        "skillworks.stats.improvement_interval": {"x": scores, "y": scores, "reps": 20},
        "skillworks.stats.profile_band": {"scores": scores, "taus": [0.5, 1.0], "reps": 20},
        "skillworks.stats.curve_band": {"curves": np.arange(12.0).reshape(3, 4), "reps": 20},
    }


@pytest.fixture(scope="module")
def minimal(tmp_path_factory) -> dict[str, dict]:
    return _minimal_arguments(tmp_path_factory.mktemp("walk"))


def _owner(key: str):
    parts = key.removesuffix(".__init__").split(".")
    for i in range(len(parts) - 1, 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise LookupError(key)


def _parameters(key: str, target) -> dict:
    if isinstance(target, type) and dataclasses.is_dataclass(target):
        return field_specs(target)[0]
    return DECLARED[key][0]


def _required_fields(target) -> dict:
    """A dataclass's fields without defaults, filled with small valid values of their declared kind."""
    out = {}
    specs = field_specs(target)[0]
    for f in dataclasses.fields(target):
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            spec = specs.get(f.name)
            out[f.name] = 2 if spec is not None and "integer" in describe(spec) else 0.5
    return out


NOT_WALKED = {"skillworks.sweep.backends.RayBackend.__init__": "it starts or joins a Ray cluster "
                                                               "(tests/test_ray_cluster.py drives it)"}
CASES = [(key, name) for key in sorted(DECLARED) if key not in NOT_WALKED for name in _parameters(key, _owner(key))]
BAD = st.sampled_from([None, True, False, "1", "0.5", "", float("nan"), float("inf"), -float("inf"), -1, 0, 1, 2,
                       0.5, -0.5, 1.5, 3.0, 2 ** 40, 10 ** 12, 1e300, -2 ** 40, (), [1], {}, np.int64(2),
                       np.float64(0.5), np.bool_(True), complex(1, 1), "velocity", "sparse", "rgb_array"])


SKIPPED = {
    # worlds
    "worlds.physics.Agent": "built by the disk worlds from their declared parameters, never by a user",
    "worlds.physics.Block": "built by the kitchen from its declared block sizes and masses",
    "worlds.render.Renderer": "drawing only; its size is the world's declared render_size",
    "worlds.render.HumanWindow": "a pygame window, opened only by render_mode='human'",
    "worlds.layout.Layout": "made by Layout.from_string from text (its errors give line and column)",
    "worlds.validation.Pair": "a declaration, not a setting",
    # settings held by a declared configuration
    "options.learners.QLearning": "its settings are TabularConfig's, declared there",
    "options.learners.SARSA": "its settings are TabularConfig's, declared there",
    "options.learners.LinearQLearning": "its settings are LinearConfig's, declared there",
    "options.gradient.OptionPolicyGradient": "its settings are OptionPGConfig's and SoftmaxOptionPolicy's, declared there",
    "options.critic.tabular.TabularOptionCritic": "its settings are OptionCriticConfig's, declared there",
    "options.critic.neural.TorchOptionCritic": "its settings are TorchOptionCriticConfig's, declared there",
    "options.core.values.MonteCarlo": "its settings are MonteCarloConfig's, declared there",
    "options.core.values.TD0": "its settings are TD0Config's, declared there",
    "options.core.values.NStepTD": "its settings are NStepTDConfig's, declared there",
    "options.core.values.TDLambda": "its settings are TDLambdaConfig's, declared there",
    "skills.gradients.Reinforce": "its settings are ReinforceConfig's, declared there",
    "skills.gradients.ActorCritic": "its settings are ActorCriticConfig's, declared there",
    "skills.gradients.PPO": "its settings are PPOConfig's, declared there",
    "skills.natural.NaturalPolicyGradient": "its settings are NaturalPGConfig's, declared there",
    "skills.natural.EpisodicNAC": "its settings are NaturalConfig's, declared there",
    "skills.ddpg.DDPG": "its settings are DDPGConfig's, declared there",
    "skills.bayesopt.BayesOpt": "its settings are BayesOptConfig's, declared there",
    "skills.lqr.MPC": "its settings are MPCConfig's and ILQRConfig's, declared there",
    "skillworks.tasks.minigrid.agent.MiniGridAgent": "its settings are AgentConfig's, declared there",
    "skillworks.tasks.minigrid.skills.NavigationSkill": "its settings are NavigationConfig's, declared there",
    "skillworks.tasks.pusht.motion.PushSkill": "its settings are MotionConfig's, declared there",
    # options and regions: their errors name the option or region
    "options.option.Option": "time_limit is checked by check_count with the option's name in the message",
    "options.option.PrimitiveOption": "an action and a name; the action is checked against the world's space",
    "options.option.TabularOption": "arrays checked for shape against each other, naming the option",
    "options.regions.Region": "a name and a callable",
    "options.regions.CellRegion": "cells checked against the layout, naming the region",
    "options.regions.LogisticRegion": "threshold checked in (0, 1) with a RegionError naming the region",
    "skills.dynamics.LinearGaussianModel": "lam checked by check_positive (a declaration with a fast path)",
    "skills.dynamics.LocallyWeightedModel": "lam and bandwidth checked by check_positive and against the data",
    "skills.dmp_coupling.ObstacleAvoidance": "obstacle arrays checked for shape when the DMP uses them",
    "skills.lqr.QuadraticCost": "matrices checked for shape and symmetry by the solvers",
    "skills.optimizers.Optimizer": "a base class: x0 is checked (non-empty, finite), each optimizer declares the rest",
    "skills.policies.TorchPolicy": "a base class: each policy declares its own parameters",
    "skills.velocity.WithSettings": "a wrapper of a skill, no settings of its own",
    "options.abstraction.RoomAbstraction": "a Layout and the observation's position indices, checked against it",
    "options.abstraction.CellAbstraction": "a Layout and the observation's position indices, checked against it",
    "options.abstraction.OneHot": "wraps an abstraction (a callable)",
    "options.abstraction.Concat": "wraps feature maps (callables)",
    "options.core.protocol.Budget": "total_steps and total_episodes are checked by check_count when learn is called",
    "options.core.rollout.PrimitiveLoop": "built by the learners from their declared settings",
    "options.core.values.Estimator": "a base class: each estimator's configuration is declared",
    "options.critic.tabular.ModelSampler": "sampling tables built by the option critic from a TabularMDP",
    # values the library builds and returns: results, records, views over a world
    **{name: "a result or record the library builds and returns, not a setting" for name in (
        "options.execution.OptionResult", "options.core.transition.Transition", "options.batched_learners.TabularRun",
        "options.batched_learners.BatchedResult", "options.critic.theory.ExactOptionValues", "options.models.TabularMDP",
        "options.models.OptionModels", "skills.dmp_system.Maps", "skills.gps.GuidingTrajectory",
        "skills.gps.GPSResult", "skills.lqr.LQRSolution", "skills.lqr.ILQRResult", "skills.natural.Episode",
        "skills.optimizers.History", "skills.optimizers.Result", "skills.reps.StepREPSUpdate",
        "skills.tracking.ClosedLoopResult", "skillworks.baselines.BudgetReport", "skillworks.stats.Interval",
        "skillworks.experiments.option_critic.TransferRun", "skillworks.tasks.cartpole.trials.FeedbackPlan",
        "skillworks.tasks.minigrid.agent.AgentResult", "skillworks.tasks.minigrid.state.RoomMap",
        "skillworks.tasks.minigrid.world.TaskSpec", "skillworks.tasks.pusht.motion.Push",
        "skillworks.tasks.pusht.world.BlockShape", "skillworks.sweep.tasks.Task", "skillworks.registry.Experiment",
        "skillworks.tasks.hallway.skill_training.DiskBatch", "skillworks.tasks.kitchen.rank_posterior.OrderModel")},
    **{name: "a view over a world it is given, no settings of its own" for name in (
        "skillworks.tasks.kitchen.options.KitchenView", "skillworks.tasks.kitchen.options.BlockStatus",
        "skillworks.tasks.kitchen.options.HeldBlock", "skillworks.tasks.kitchen.order.TaskView",
        "skillworks.tasks.kitchen.order.StackedSkill", "skillworks.tasks.kitchen.order.PlacedStatus",
        "skillworks.tasks.kitchen.order.OrderStatus", "skillworks.tasks.minigrid.options.GoTo",
        "skillworks.tasks.minigrid.options.Interact", "skillworks.tasks.minigrid.options.HighLevelState",
        "skillworks.tasks.minigrid.world.MiniGridWorld", "skillworks.tasks.pusht.planner.PushPlanner")},
    **{name: "a command line: its config is declared, its paths go through out_folder" for name in (
        "skillworks.commands.Command", "skillworks.experiments.course.CourseCommand",
        "skillworks.experiments.option_critic.TransferCommand",
        "skillworks.experiments.option_learning.OptionLearningCommand",
        "skillworks.tasks.hallway.continuous.ContinuousCommand", "skillworks.tasks.hallway.experiment.HallwayCommand",
        "skillworks.tasks.kitchen.experiment.KitchenCommand")},
    **{name: "checked in __post_init__ by check_ranges: annotation types and declared ranges in one pass" for name in (
        "skillworks.tasks.hallway.experiment.HallwayConfig", "skillworks.tasks.hallway.continuous.ContinuousConfig",
        "skillworks.tasks.hallway.seds.SedsHallwayConfig", "skillworks.tasks.kitchen.experiment.KitchenConfig",
        "skillworks.experiments.option_critic.TransferConfig",
        "skillworks.experiments.option_learning.OptionLearningConfig")},
    "skillworks.runs.CsvLog": "a file it appends to; its path is checked by the run folder that opens it",
    "skillworks.runs.RunFolder": "a folder: refused when locked, of another config, or a file (check_folder first)",
    "skillworks.sweep.runner.Sweep": "its workers go to LocalBackend or RayBackend, declared there",
    "skillworks.sweep.spec.SweepSpec": "read from a sweep file by load_spec, whose checks name the file and the key",
}
"""Public classes that take parameters but have no declaration of their own, each with the reason."""


def _is_declared(cls: type) -> bool:
    return hasattr(cls.__init__, "__declared__") or hasattr(cls, "__declared_fields__")


def test_every_public_class_that_takes_parameters_is_declared_or_skipped_with_a_reason():
    missing, stale = [], [key for key in SKIPPED if _owner_or_none(key) is None]
    for name in PACKAGES:
        package = importlib.import_module(name)
        for info in pkgutil.walk_packages(package.__path__, f"{name}."):
            if info.name.endswith("__main__"):
                continue
            module = importlib.import_module(info.name)
            for cls_name, cls in vars(module).items():
                if (not isinstance(cls, type) or cls.__module__ != info.name or cls_name.startswith("_")
                        or issubclass(cls, BaseException)):
                    continue
                try:
                    parameters = [p for p in inspect.signature(cls).parameters.values()
                                  if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]
                except (TypeError, ValueError):
                    continue
                key = f"{info.name}.{cls_name}"
                if parameters and not _is_declared(cls) and key not in SKIPPED:
                    missing.append(key)
    assert missing == [] and stale == [], (missing, stale)


def _owner_or_none(key: str):
    try:
        return _owner(key)
    except (LookupError, AttributeError):
        return None


def _call(target, arguments: dict):
    if isinstance(target, type) and dataclasses.is_dataclass(target):
        return target(**{**_required_fields(target), **arguments})
    return target(**arguments)


@pytest.mark.parametrize("key, name", CASES, ids=[f"{k.removesuffix('.__init__')}:{n}" for k, n in CASES])
@settings(deadline=None)
@given(value=BAD)
def test_every_declared_parameter_is_accepted_and_works_or_refused_naming_it(key, name, value, minimal):
    target = _owner(key)
    spec = _parameters(key, target)[name]
    arguments = {**minimal.get(key, {}), name: value}
    try:
        check(value, spec, name)
        allowed = True
    except (ValueError, TypeError):
        allowed = False
    try:
        obj = _call(target, arguments)
    except (ValueError, TypeError) as e:   # refused as declared, or by a rule tying several parameters together
        assert allowed or re.search(rf"\b{name}\b", str(e)), f"the refusal does not name {name}: {e}"
        return
    assert allowed, f"{key}({name}={value!r}) was accepted, but its declaration refuses it"
    if hasattr(obj, "reset") and hasattr(obj, "action_space"):     # a world: it resets and steps
        obj.reset(seed=0)
        obj.step(np.zeros(obj.n_envs, dtype=int) if hasattr(obj, "n_envs") else obj.action_space.sample())
    if callable(getattr(obj, "close", None)):                      # a world's window, a backend's workers
        obj.close()

