"""The one learner protocol of Skillworks: verbs, shapes, statistics and the save/load base.

Every learner — tabular or neural, primitive-level or option-level — is a
:class:`Learner` and speaks the same verbs (those of stable-baselines3, extended
by masks)::

    learner.learn(env, total_steps=None, total_episodes=None, callback=None, progress_bar=False) -> learner
    learner.predict(observation, state=None, episode_start=None, deterministic=False, action_masks=None)
        -> (action, state)
    learner.save(path);  Class.load(path, **code) -> learner

* ``learn`` runs until ``total_steps`` primitive steps or ``total_episodes``
  episodes have passed (whichever comes first; at least one must be given).  The
  last episode is cut (``truncated``) when the step budget runs out inside it.  An
  option-level learner's ``env`` is an :class:`options.env.OptionsEnv`: its actions
  are options.  ``learn`` may be called again to continue learning.
* ``predict`` has stable-baselines3's signature and sb3-contrib's ``action_masks``
  keyword, so that SB3's ``evaluate_policy`` (and the maskable one) drive every learner.
  It returns ``(action, state)``: ``state`` is ``None`` for memoryless learners and the
  running option for call-and-return ones (option-critic), which take it back through
  ``state=``; ``episode_start=True`` drops it.  ``action_masks`` (``bool[n]``) restricts
  the choice to the allowed actions or options; a learner whose actions cannot be
  masked (continuous ones) raises ``ValueError`` when given one.  ``deterministic``
  defaults to ``False`` (a sample of the behaviour policy), as in SB3.  A batch — one
  more leading axis than the learner's observations (:meth:`Learner.observation_ndim`),
  as a vectorised env hands it — gives a batch of actions, of states (or ``None``) and
  takes a batch of masks and of ``episode_start`` flags.
* ``callback(stats)`` is called after every episode with that episode's
  statistics; returning ``False`` (and only ``False``) stops ``learn`` at once.
* Per-episode statistics are dictionaries with at least the keys of
  :data:`STATS_KEYS`: ``steps`` (primitive steps), ``decisions`` (option choices;
  equal to ``steps`` for primitive learners), ``return`` (discounted), ``success``
  (the episode terminated, i.e. reached its goal) and ``truncated``.  They
  accumulate in ``learner.episode_stats`` over every ``learn`` call.
* ``save`` writes the :mod:`options.core.checkpoint` format: ``kind``, ``version``, the
  learner's configuration and arrays, its generator states and counters, so that a
  loaded learner predicts identically and continues learning identically.  Every
  failure to load is a :class:`~options.core.checkpoint.CheckpointError`.  Code (feature
  maps, options) is not saved: pass it again to ``load`` as keywords.

Generators: a learner owns one ``numpy.random.Generator`` seeded by its ``seed``;
the first episode of its life resets the world with ``reset(seed=seed)``, later
episodes continue the world's own generator.  :class:`options.env.OptionsEnv`
draws option terminations from a generator of its own, derived from the reset seed.

Concrete subclasses register themselves (:func:`registered`); the conformance
test loops over that registry, so a learner added without a conformance case fails it.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Callable
from typing import Any, ClassVar, TypedDict

import numpy as np
from tqdm.auto import tqdm

from . import checkpoint
from .checks import check_count, check_natural
from .saveable import Checkpointable

__all__ = [
    "Learner", "EpisodeStats", "Callback", "STATS_KEYS", "Budget", "episode_stats", "registered", "check_mask",
    "env_observation_ndim",
    "optimizer_state", "load_optimizer_state",
]

STATS_KEYS = ("steps", "decisions", "return", "success", "truncated")


EpisodeStats = TypedDict("EpisodeStats", {"steps": int, "decisions": int, "return": float, "success": bool,
                                           "truncated": bool})
"""The statistics every learner reports for every episode (more keys may follow)."""


Callback = Callable[[dict[str, Any]], "bool | None"]
"""``callback(stats) -> bool | None``: called after each episode; ``False`` stops learning."""


def episode_stats(steps: int, decisions: int, ret: float, success: bool, truncated: bool,
                  **extra: Any) -> dict[str, Any]:
    """The per-episode statistics dictionary (keys :data:`STATS_KEYS`, then ``extra``)."""
    return {"steps": int(steps), "decisions": int(decisions), "return": float(ret), "success": bool(success),
            "truncated": bool(truncated), **extra}


class Budget:
    """What ``learn`` may still spend: ``total_steps`` primitive steps and/or ``total_episodes`` episodes."""

    def __init__(self, total_steps: int | None = None, total_episodes: int | None = None):
        self.total_steps = check_count(total_steps, "total_steps")
        self.total_episodes = check_count(total_episodes, "total_episodes")
        if self.total_steps is None and self.total_episodes is None:
            raise ValueError("learn needs total_steps or total_episodes (a positive integer)")
        self.steps = 0
        self.episodes = 0

    @property
    def steps_left(self) -> int | None:
        """Primitive steps left, ``None`` without a step budget."""
        return None if self.total_steps is None else self.total_steps - self.steps

    @property
    def spent(self) -> bool:
        return ((self.total_steps is not None and self.steps >= self.total_steps)
                or (self.total_episodes is not None and self.episodes >= self.total_episodes))

    def add(self, steps: int, episodes: int = 1) -> None:
        self.steps += int(steps)
        self.episodes += int(episodes)

    def progress_bar(self, enabled: bool, desc: str):
        """A tqdm bar over the tighter budget (episodes when both are given)."""
        unit = "episode" if self.total_episodes is not None else "step"
        total = self.total_episodes if self.total_episodes is not None else self.total_steps
        return tqdm(total=total, disable=not enabled, desc=desc, unit=unit, leave=False)

    def advance(self, bar, steps: int, episodes: int = 1) -> None:
        """:meth:`add`, and move ``bar`` by the same amount in its unit."""
        self.add(steps, episodes)
        bar.update(episodes if self.total_episodes is not None else steps)


_REGISTRY: dict[str, type[Learner]] = {}


def registered() -> dict[str, type[Learner]]:
    """Every concrete learner class imported so far, by qualified name (``module.Class``)."""
    return dict(sorted(_REGISTRY.items()))


class Learner(Checkpointable):
    """The base of every learner: the shared verbs, statistics, callback rule, on the one save/load base.

    Subclasses set ``kind`` (the checkpoint kind) and ``version``, and implement
    :meth:`learn`, :meth:`_predict` (which :meth:`predict` calls), :meth:`_get_state` and :meth:`_from_state`
    (save and load are :class:`~options.core.saveable.Checkpointable`'s).
    They call :meth:`_init_protocol` in ``__init__``.
    """

    kind: ClassVar[str] = ""
    version: ClassVar[int] = 1

    episode_stats: list[dict[str, Any]]
    num_timesteps: int
    num_episodes: int

    def __init_subclass__(cls, **kwargs: Any):
        super().__init_subclass__(**kwargs)
        abstract = any(getattr(getattr(cls, name, None), "__isabstractmethod__", False) for name in dir(cls))
        if not abstract and not cls.__name__.startswith("_"):
            if not cls.kind:
                raise TypeError(f"learner {cls.__name__} needs a checkpoint kind")
            _REGISTRY[f"{cls.__module__}.{cls.__qualname__}"] = cls

    def _init_protocol(self, seed: int | None) -> None:
        """Counters, statistics and the learner's generator (``self.rng``, seeded by ``seed``)."""
        self.seed = check_natural(seed, "seed", optional=True)
        self.rng = np.random.default_rng(self.seed)
        self.episode_stats = []
        self.num_timesteps = 0
        self.num_episodes = 0

    # ------------------------------------------------------------------ verbs
    @abstractmethod
    def learn(self, env: Any, total_steps: int | None = None, total_episodes: int | None = None,
              callback: Callback | None = None, progress_bar: bool = False) -> Learner:
        """Learn on ``env`` until the budget is spent or ``callback`` returns ``False``; return ``self``."""

    batched_predict: ClassVar[bool] = False
    """``True`` where :meth:`_predict` takes a whole batch of observations (and masks) at once."""

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False,
                action_masks: Any = None) -> tuple[Any, Any]:
        """``(action, state)`` for one observation or a batch of them (stable-baselines3's ``predict``).

        A batch is an observation with one more leading axis than :meth:`observation_ndim`;
        its actions come back as an array, its states as an array (``None`` where every
        state is ``None``), and ``state``, ``episode_start`` and ``action_masks`` are read
        per row.  ``episode_start`` (true for a row) drops that row's ``state``.
        """
        ndim = self.observation_ndim()
        if ndim is None or np.ndim(observation) <= ndim:
            fresh = episode_start is not None and bool(np.any(episode_start))
            return self._predict(observation, None if fresh else state, deterministic, action_masks)
        if self.batched_predict and state is None:
            return self._predict(observation, None, deterministic, action_masks)
        n = len(observation)
        starts = np.zeros(n, bool) if episode_start is None else np.asarray(episode_start, bool).reshape(n)
        states = [None] * n if state is None else list(state)
        if len(states) != n:
            raise ValueError(f"state holds {len(states)} entries for a batch of {n} observations")
        masks = [None] * n if action_masks is None else list(np.asarray(action_masks))
        if len(masks) != n:
            raise ValueError(f"action_masks holds {len(masks)} masks for a batch of {n} observations")
        pairs = [self._predict(observation[i], None if starts[i] else states[i], deterministic, masks[i])
                 for i in range(n)]
        actions = np.asarray([a for a, _ in pairs])
        new_states = [s for _, s in pairs]
        return actions, None if all(s is None for s in new_states) else np.asarray(new_states)

    @abstractmethod
    def _predict(self, observation: Any, state: Any, deterministic: bool, mask: np.ndarray | None) -> tuple[Any, Any]:
        """``(action, state)`` for one observation (or a batch, where :attr:`batched_predict`)."""

    def observation_ndim(self) -> int | None:
        """Axes of one observation: those of the learner's env (``self.env``) where it keeps one, else 0 (an
        integer state); ``None`` when the learner cannot tell, and :meth:`predict` then never reads an
        observation as a batch."""
        env = getattr(self, "env", None)
        return 0 if env is None else env_observation_ndim(env)

    def next_reset_seed(self) -> int | None:
        """The seed of the next world reset: the learner's seed for its first episode, then ``None``."""
        return self.seed if self.num_episodes == 0 else None

    def record_episode(self, stats: dict[str, Any], callback: Callback | None) -> bool:
        """Record an episode's statistics; ``True`` if ``callback`` asks to stop (returns ``False``)."""
        self.episode_stats.append(stats)
        self.num_timesteps += int(stats["steps"])
        self.num_episodes += 1
        return callback is not None and callback(stats) is False

    def _learn_episodes(self, budget: Budget, episode: Callable[[], dict[str, Any]], callback: Callback | None,
                        progress_bar: bool) -> None:
        """The episode loop of ``learn``: ``episode()`` (one episode within ``budget``; its statistics) until
        the budget is spent or ``callback`` stops, each counted on ``budget``, its bar and
        :meth:`record_episode`."""
        bar = budget.progress_bar(progress_bar, type(self).__name__)
        try:
            while not budget.spent:
                stats = episode()
                budget.advance(bar, stats["steps"])
                if self.record_episode(stats, callback):
                    break
        finally:
            bar.close()

    # ------------------------------------------------------------------ save / load
    # save(path) and load(path, **code) are Checkpointable's; a learner gives _get_state / _from_state,
    # and this base adds (and restores) the generator state, the counters and the statistics.
    def _checkpoint_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        config, arrays = self._get_state()
        config = dict(config) | {"__protocol__": {
            "seed": self.seed, "rng_state": _jsonable_state(self.rng.bit_generator.state),
            "num_timesteps": self.num_timesteps, "num_episodes": self.num_episodes,
            "episode_stats": [_jsonable_stats(s) for s in self.episode_stats]}}
        return config, arrays

    @classmethod
    def _restore(cls, config: dict[str, Any], arrays: dict[str, np.ndarray], **code: Any) -> Learner:
        config = dict(config)
        proto = config.pop("__protocol__")
        if not isinstance(proto, dict):
            raise checkpoint.CheckpointError("__protocol__ must be an object")
        seed = proto["seed"]
        if seed is not None and (not checkpoint.is_int(seed) or seed < 0):
            raise checkpoint.CheckpointError(f"seed must be a non-negative integer or null, got {seed!r:.60}")
        counters = {k: proto[k] for k in ("num_timesteps", "num_episodes")}
        for k, v in counters.items():
            if not checkpoint.is_int(v) or v < 0:
                raise checkpoint.CheckpointError(f"{k} must be a non-negative integer, got {v!r:.60}")
        if not isinstance(proto["episode_stats"], list) or \
                not all(isinstance(s, dict) for s in proto["episode_stats"]):
            raise checkpoint.CheckpointError("episode_stats must be a list of objects")
        learner = super()._restore(config, arrays, **code)    # sizes checked, then _from_state
        learner.seed = seed
        checkpoint.set_generator_state(learner.rng, proto["rng_state"])
        learner.num_timesteps = counters["num_timesteps"]
        learner.num_episodes = counters["num_episodes"]
        learner.episode_stats = [dict(s) for s in proto["episode_stats"]]
        return learner


def _jsonable_state(state: dict[str, Any]) -> dict[str, Any]:
    return {k: (_jsonable_state(v) if isinstance(v, dict) else int(v) if isinstance(v, np.integer) else v)
            for k, v in state.items()}


def _jsonable_stats(stats: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in stats.items():
        if isinstance(v, (bool, np.bool_)):
            out[k] = bool(v)
        elif isinstance(v, (int, np.integer)):
            out[k] = int(v)
        elif isinstance(v, (float, np.floating)):
            out[k] = float(v) if math.isfinite(v) else str(float(v))
        elif isinstance(v, (str, type(None))):
            out[k] = v
        else:
            out[k] = repr(v)
    return out


# ---------------------------------------------------------------------- masks
_BOOL = np.dtype(bool)


def env_observation_ndim(env: Any) -> int | None:
    """Axes of one observation of ``env`` (``len(observation_space.shape)``); ``None`` without a shaped space."""
    space = getattr(env, "observation_space", None)
    shape = getattr(space, "shape", None)
    return None if shape is None else len(shape)


def check_mask(mask: Any, n: int, nonempty: bool = False) -> np.ndarray | None:
    """The one check of a mask over ``n`` actions or options: ``None``, or a boolean array of shape ``(n,)``.

    Every selection rule, learner and policy passes its mask through here, so a mask of the
    wrong shape is never broadcast and a mask of 0/1 integers or floats is never read as
    indices or truth values.  ``nonempty`` also refuses a mask that allows nothing (callers
    that report an empty initiation set in their own words leave it off).
    """
    if mask is None:
        return None
    if type(mask) is np.ndarray and mask.dtype is _BOOL and mask.shape == (n,):  # the hot path
        checked = mask
    else:
        checked = mask if type(mask) is np.ndarray else np.asarray(mask)
        if checked.dtype != np.bool_:
            raise ValueError(f"mask must be a boolean array (dtype bool), got dtype {checked.dtype}")
        if checked.shape != (n,):
            raise ValueError(f"mask has shape {checked.shape}, expected ({n},)")
    if nonempty and not checked.any():
        raise ValueError("mask allows no action (all False)")
    return checked


# ---------------------------------------------------------------------- torch optimiser state
def optimizer_state(optimizer: Any, prefix: str = "optimizer") -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """A torch optimiser's ``state_dict`` as ``(config, arrays)`` for the checkpoint format.

    Tensors of the per-parameter state become arrays ``{prefix}/{param}/{name}``; the
    parameter groups (plain numbers) go into the JSON config.  Saving this is what makes
    continued learning after :meth:`Learner.load` identical (Adam's moments and step counts).
    """
    sd = optimizer.state_dict()
    arrays, scalars = {}, {}
    for pid, st in sd["state"].items():
        for name, value in st.items():
            key = f"{prefix}/{pid}/{name}"
            if hasattr(value, "detach"):
                arrays[key] = value.detach().cpu().numpy().copy()
            else:
                scalars[key] = value
    return {"param_groups": sd["param_groups"], "scalars": scalars}, arrays


def load_optimizer_state(optimizer: Any, config: dict[str, Any], arrays: dict[str, np.ndarray],
                         prefix: str = "optimizer") -> None:
    """Inverse of :func:`optimizer_state` into an optimiser built over the same parameters."""
    import torch

    state: dict[int, dict[str, Any]] = {}
    for key, value in arrays.items():
        head, _, rest = key.partition("/")
        if head != prefix:
            continue
        pid, _, name = rest.partition("/")
        state.setdefault(int(pid), {})[name] = torch.from_numpy(np.array(value))
    for key, value in config["scalars"].items():
        _, pid, name = key.split("/", 2)
        state.setdefault(int(pid), {})[name] = value
    optimizer.load_state_dict({"state": state, "param_groups": config["param_groups"]})
