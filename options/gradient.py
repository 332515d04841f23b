"""Policy gradient over options: a softmax policy trained by REINFORCE with a baseline.

The high-level policy picks among the options available in ``s`` (the initiation mask ``O(s)``):

    π(o|s) = exp(h(s, o)) / Σ_{o' ∈ O(s)} exp(h(s, o')),    h(s, o) = θ_o · x(s)

with ``x(s)`` one-hot (tabular: ``θ`` is a ``[n_states, n_options]`` table) or
``features(obs)`` (linear: one weight vector per option).  The score is

    ∇_θ log π(o|s) = x(s) (e_o − π(·|s))ᵀ        (zero for options outside O(s)).

REINFORCE with a baseline on the SMDP transitions ``(s_t, o_t, R_t, d_t)`` of one
episode (``R_t = Σ γ^i r_i`` and ``d_t = γ^k`` of the option, :mod:`options.core.transition`):

    G_t = R_t + d_t G_{t+1}                         (options.core.values.discounted_returns)
    θ  ← θ + α Γ_t (G_t − b(s_t)) ∇_θ log π(o_t|s_t),    Γ_t = Π_{i<t} d_i

where ``b`` is any shared value estimator of :mod:`options.core.values` (``MonteCarlo``,
``TD0``, … on a ``Tabular`` or ``Linear`` representation), evaluated before it
learns from the episode, and then updated with the same transitions.  All
scores use the ``θ`` that chose the options (the update is applied at the
episode's end).  ``discount_weighting=False`` drops ``Γ_t`` (the common, biased
variant that weighs late decisions as much as early ones).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from worlds.validation import LIMITS, check_table, declare, declare_fields, integer, optional

from .core import checkpoint
from .core.saveable import embed, embedded
from .models import OptionModels
from .core.protocol import check_mask
from .smdp import OptionLearner
from .core.transition import Transition
from .core.values import Estimator, discounted_returns

__all__ = ["SoftmaxOptionPolicy", "OptionPolicyGradient", "OptionPGConfig", "policy_values"]


class SoftmaxOptionPolicy:
    """``π(o|s) ∝ exp(θ_o · x(s))`` over available options; tabular or linear in features.

    Give ``n_states`` (integer observations, one-hot ``x``) or ``features`` and ``n_features``.
    """

    @declare(n_options=integer(ge=1, le=LIMITS["size"]), n_states=optional(integer(ge=1, le=LIMITS["table"])),
             n_features=optional(integer(ge=1, le=LIMITS["table"])))
    def __init__(self, n_options: int, n_states: int | None = None,
                 features: Callable[[Any], np.ndarray] | None = None, n_features: int | None = None):
        if (n_states is None) == (features is None):
            raise ValueError("give either n_states (tabular) or features and n_features (linear), not both")
        if features is not None and n_features is None:
            raise ValueError("a linear policy needs n_features")
        self.n_options = n_options
        self.tabular = features is None
        self.features = features
        self.n_weights = n_states if self.tabular else n_features
        check_table(self.n_weights, n_options, "SoftmaxOptionPolicy")
        self.theta = np.zeros((self.n_weights, self.n_options))

    def encode(self, obs: Any) -> int | np.ndarray:
        if self.tabular:
            s = int(obs)
            if s != obs or not 0 <= s < self.n_weights:
                raise ValueError(f"state {obs!r} is not an integer in [0, {self.n_weights})")
            return s
        x = np.asarray(self.features(obs), float)
        if x.shape != (self.n_weights,):
            raise ValueError(f"features({obs!r}) has shape {x.shape}, expected ({self.n_weights},)")
        return x

    def preferences(self, obs: Any) -> np.ndarray:
        """``h(s, ·) = θᵀ x(s)``."""
        x = self.encode(obs)
        return self.theta[x].copy() if self.tabular else x @ self.theta

    def probs(self, obs: Any, mask: np.ndarray | None = None) -> np.ndarray:
        """``π(·|s)``, zero outside ``mask``."""
        return _softmax(self.preferences(obs), mask)

    def score(self, obs: Any, option: int, mask: np.ndarray | None = None) -> np.ndarray:
        """``∇_θ log π(option|s)`` as a dense ``[n_weights, n_options]`` array."""
        g = np.zeros_like(self.theta)
        self._add_score(g, self.encode(obs), option, mask, 1.0)
        return g

    def _add_score(self, out: np.ndarray, x, option: int, mask: np.ndarray | None, scale: float) -> None:
        p = _softmax(self.theta[x] if self.tabular else x @ self.theta, mask)
        e = -p
        e[option] += 1.0
        if self.tabular:
            out[x] += scale * e
        else:
            out += scale * np.outer(x, e)


def _softmax(h: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    allowed = np.ones(len(h), bool) if mask is None else check_mask(mask, len(h))
    if not allowed.any():
        raise ValueError("no option may start in this state (the initiation mask is all False)")
    z = np.where(allowed, h, -np.inf)
    e = np.exp(z - z[allowed].max())
    return e / e.sum()


@declare_fields()
@dataclass
class OptionPGConfig:
    """Policy step ``alpha``, ``discount_weighting`` (the ``Γ_t`` factor) and the seed."""

    alpha: float = 0.1
    discount_weighting: bool = True
    seed: int | None = None

    def __post_init__(self):
        if not self.alpha > 0:
            raise ValueError(f"alpha must be positive, got {self.alpha}")


class OptionPolicyGradient(OptionLearner):
    """REINFORCE with a baseline over options (module docstring), on an :class:`options.env.OptionsEnv`.

    Args:
        n_options: number of options (the columns of ``θ``).
        n_states: tabular policy over integer states; or ``features`` + ``n_features`` for a linear one.
        alpha: policy step size.
        baseline: a shared estimator from :mod:`options.core.values` (e.g.
            ``MonteCarlo(Tabular(n_states))``), or ``None`` for plain REINFORCE.
        discount_weighting: multiply each term by ``Γ_t``.
        seed: seeds option sampling.
    """

    kind = "learner.option_pg"
    version = 3
    reads = (2,)
    """Version 2 kept the baseline in a second file, ``<path>.baseline.npz``; :meth:`_upgrade` folds it in."""

    def __init__(self, n_options: int, n_states: int | None = None,
                 features: Callable[[Any], np.ndarray] | None = None, n_features: int | None = None,
                 alpha: float = 0.1, baseline: Estimator | None = None, discount_weighting: bool = True,
                 seed: int | None = None):
        self.config = OptionPGConfig(alpha, discount_weighting, seed)  # checks them
        self._init_protocol(seed)
        self.policy = SoftmaxOptionPolicy(n_options, n_states, features, n_features)
        if baseline is not None and not isinstance(baseline, Estimator):
            raise TypeError(f"baseline must be an options.core.values estimator, got {type(baseline).__name__}")
        self.baseline = baseline
        self._episode: list[Transition] = []
        self._masks: list[np.ndarray | None] = []
        self._mask: np.ndarray | None = None

    @property
    def n_options(self) -> int:
        return self.policy.n_options

    # -- acting
    def act(self, obs: Any, mask: np.ndarray | None = None) -> int:
        """Sample ``o ~ π(·|s)`` among available options."""
        self._mask = mask
        p = self.policy.probs(obs, mask)
        return int(np.searchsorted(np.cumsum(p), self.rng.random() * p.sum(), side="right").clip(0, len(p) - 1))

    def _predict(self, observation: Any, state: Any, deterministic: bool,
                 mask: np.ndarray | None) -> tuple[int, None]:
        """``(most probable available option, None)`` (lowest index among ties), or a sample."""
        if not deterministic:
            return self.act(observation, mask), None
        return int(np.argmax(self.policy.probs(observation, mask))), None

    def observation_ndim(self) -> int | None:
        """0 for integer states; with features, the axes of the observations it learned on (``None`` before)."""
        if self.policy.tabular:
            return 0
        return self.learned_observation_ndim()

    # -- learning
    def begin_episode(self) -> None:
        self._episode, self._masks = [], []

    def observe(self, t: Transition, next_mask: np.ndarray, done: bool, trace: Sequence[Transition]) -> int | None:
        """Keep the transition (with the mask it was chosen under); at the episode's end, :meth:`update_episode`."""
        self._episode.append(t)
        self._masks.append(self._mask)
        if done:
            self.update_episode(self._episode, self._masks)
            return None
        return self.act(t.next_obs, next_mask)

    def update_episode(self, transitions: Sequence[Transition], masks: Sequence[np.ndarray | None]) -> np.ndarray:
        """Apply the REINFORCE step for one finished episode of SMDP transitions; return the advantages.

        ``transitions[t].action`` is the option index chosen in ``transitions[t].obs``
        under ``masks[t]``.  A truncated last transition bootstraps ``G`` from the baseline.
        """
        if len(transitions) != len(masks):
            raise ValueError(f"{len(transitions)} transitions but {len(masks)} masks")
        if not transitions:
            return np.zeros(0)
        last = transitions[-1]
        boot = 0.0
        if last.truncated and last.discount > 0 and self.baseline is not None:
            boot = self.baseline.value(last.next_obs)
        G = discounted_returns(transitions, bootstrap=boot)
        b = np.array([self.baseline.value(t.obs) for t in transitions]) if self.baseline is not None \
            else np.zeros(len(transitions))
        gamma_t = np.concatenate([[1.0], np.cumprod([t.discount for t in transitions[:-1]])]) \
            if self.config.discount_weighting else np.ones(len(transitions))
        adv = G - b
        step = np.zeros_like(self.policy.theta)
        for t, m, a, w in zip(transitions, masks, adv, gamma_t):
            if w * a != 0.0:
                self.policy._add_score(step, self.policy.encode(t.obs), int(t.action), m, w * a)
        self.policy.theta += self.config.alpha * step
        if self.baseline is not None:
            for t in transitions:
                self.baseline.update(t)
        return adv

    # -- persistence: one file, θ, the configuration, the generator state and the baseline under ``baseline/…``
    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        cfg = asdict(self.config) | {"n_options": self.policy.n_options, "tabular": self.policy.tabular,
                                     "n_weights": self.policy.n_weights}
        arrays = {"theta": self.policy.theta}
        baseline = None
        if self.baseline is not None:
            baseline, parts = embed(self.baseline, "baseline")
            arrays |= parts
        return cfg | {"baseline": baseline}, arrays

    @classmethod
    def _upgrade(cls, version: int, config: dict[str, Any], arrays: dict[str, np.ndarray],
                 path: Path | None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """Version 2 → 3: the baseline's second file, ``<path>.baseline.npz``, folded in under ``baseline/``."""
        config = dict(config)
        if not isinstance(config.get("baseline"), bool):
            raise checkpoint.CheckpointError("config 'baseline' of a version 2 checkpoint must be a boolean")
        if not config["baseline"]:
            return config | {"baseline": None}, arrays
        second = None if path is None else _baseline_path(path)
        if second is None or not second.exists():
            raise checkpoint.CheckpointError(
                f"written by version 2, which kept the baseline in a second file, {second}; that file is missing "
                f"(load the pair where they were saved together, or save again for one file)")
        meta, own = checkpoint.load(second)
        return (config | {"baseline": {k: meta[k] for k in ("kind", "version", "config")}},
                arrays | {f"baseline/{k}": v for k, v in own.items()})

    @classmethod
    def _from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray],
                    features: Callable[[Any], np.ndarray] | None = None,
                    baseline_features: Callable[[Any], np.ndarray] | None = None) -> OptionPolicyGradient:
        """A linear policy (or linear baseline) needs its feature function again (``features=``,
        ``baseline_features=``)."""
        cfg = dict(config)
        checkpoint.size(cfg, "n_weights"), checkpoint.size(cfg, "n_options")
        if not isinstance(cfg.get("tabular"), bool):
            raise checkpoint.CheckpointError("config 'tabular' must be a boolean")
        tabular, n_w = cfg.pop("tabular"), cfg.pop("n_weights")
        if not tabular and features is None:
            raise checkpoint.CheckpointError("the checkpoint holds a linear policy; pass features= "
                                             "(the feature function is code)")
        kw = {"n_states": n_w} if tabular else {"features": features, "n_features": n_w}
        saved = cfg.pop("baseline")
        baseline = None if saved is None else embedded(Estimator.registry, saved, arrays, "baseline",
                                                       features=baseline_features)
        learner = cls(cfg.pop("n_options"), alpha=cfg["alpha"], discount_weighting=cfg["discount_weighting"],
                      seed=cfg["seed"], baseline=baseline, **kw)
        learner.policy.theta = checkpoint.table(arrays, "theta", learner.policy.theta.shape)
        return learner


def _baseline_path(path: Path) -> Path:
    """Where a version 2 checkpoint ``<name>.npz`` kept its baseline: ``<name>.baseline.npz``."""
    return path.with_name(path.name.removesuffix(".npz") + ".baseline.npz")


def policy_values(probs: np.ndarray, models: OptionModels, terminal: np.ndarray) -> np.ndarray:
    """Exact ``V_π`` of a stochastic policy over options from their models.

    ``probs[s, o] = π(o|s)``; solves ``V = Σ_o π(o|s) [r_o(s) + Σ_{s'} p_o(s, s') V(s')]``, ``V(terminal) = 0``.
    """
    probs = np.asarray(probs, float)
    n = models.R.shape[1]
    if probs.shape != (n, models.n_options):
        raise ValueError(f"probs has shape {probs.shape}, expected ({n}, {models.n_options})")
    live = ~np.asarray(terminal, bool)
    P = np.einsum("so,ost->st", probs, models.M) * live[None, :] * live[:, None]
    r = np.einsum("so,os->s", probs, models.R) * live
    return np.linalg.solve(np.eye(n) - P, r)
