"""Value estimators of the policy gradients: the torch critic and the checkpointing of any baseline.

* :class:`TorchCritic` — ``V(s)`` = an MLP trained by semi-gradient TD(0):
  loss ``(r + d·V(s') − V(s))²/2`` with the target held fixed (``d = γ``, 0 at
  termination; see :class:`options.core.transition.Transition`).
* :func:`estimator_state` / :func:`estimator_from_state` — a baseline or critic as
  ``(config, arrays)`` inside a learner's checkpoint: a :class:`TorchCritic` (network
  and Adam state), an :mod:`options.core.values` estimator (its own state, embedded with
  :func:`options.core.saveable.embed`: kind, version, config and arrays), or any other
  object with ``value``/``update``, which is code and must be passed again to ``load``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch

from worlds.validation import LIMITS, declare, integer, optional, real, sizes

from options.core import checkpoint
from options.core.protocol import load_optimizer_state, optimizer_state
from options.core.transition import Transition
from options.core.saveable import embed, embedded
from options.core.values import Estimator

from .policies import mlp

__all__ = ["TorchCritic", "estimator_state", "estimator_from_state"]


def _tensor(x) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x, dtype=float), dtype=torch.float64)


class TorchCritic:
    """``V(s)`` = an MLP trained by semi-gradient TD(0) on transitions: loss ``(r + d·V(s') − V(s))²/2``.

    Offers the estimator interface ``value(obs)`` / ``update(transition)`` and the
    batched ``values(obs_batch)`` used by PPO.
    """

    @declare(obs_dim=integer(ge=1, le=LIMITS["width"]), hidden=sizes(le=LIMITS["width"]), lr=real(gt=0),
             seed=optional(integer(ge=0)))
    def __init__(self, obs_dim: int, hidden: Sequence[int] = (64,), lr: float = 1e-3, seed: int | None = None):
        torch.manual_seed(0 if seed is None else seed)
        self.obs_dim, self.hidden, self.lr = obs_dim, list(hidden), lr
        self.net = mlp([self.obs_dim, *self.hidden, 1])
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=self.lr)

    def config(self) -> dict[str, Any]:
        return {"obs_dim": self.obs_dim, "hidden": self.hidden, "lr": self.lr}

    def values(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(torch.as_tensor(obs, dtype=torch.float64))[..., 0]

    def value(self, obs: Any) -> float:
        with torch.no_grad():
            return float(self.values(_tensor(obs)[None])[0])

    def update(self, t: Transition) -> None:
        with torch.no_grad():
            target = t.reward + (t.discount * float(self.values(_tensor(t.next_obs)[None])[0]) if t.discount > 0 else 0.0)
        loss = 0.5 * (self.values(_tensor(t.obs)[None])[0] - target) ** 2
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()

    def state(self, name: str = "critic") -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """``(config, arrays)``: the network under ``{name}/…``, the Adam state under ``{name}_optimizer/…``."""
        opt_config, arrays = optimizer_state(self.optimizer, f"{name}_optimizer")
        arrays.update({f"{name}/{k}": v.detach().numpy().copy() for k, v in self.net.state_dict().items()})
        return {**self.config(), "optimizer": opt_config}, arrays

    @classmethod
    def from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray], name: str = "critic") -> TorchCritic:
        """Inverse of :meth:`state`."""
        checkpoint.check_sizes({k: config[k] for k in ("obs_dim", "hidden")})
        critic = cls(config["obs_dim"], config["hidden"], config["lr"])
        prefix = f"{name}/"
        critic.net.load_state_dict({k[len(prefix):]: torch.as_tensor(checkpoint.table(arrays, k, None))
                                    for k in arrays if k.startswith(prefix)})
        load_optimizer_state(critic.optimizer, config["optimizer"], arrays, f"{name}_optimizer")
        return critic


def estimator_state(estimator: Any, name: str) -> tuple[dict[str, Any] | None, dict[str, np.ndarray]]:
    """A baseline or critic as ``(config, arrays)``; arrays are named ``{name}/…`` (``None`` → ``(None, {})``)."""
    if estimator is None:
        return None, {}
    if isinstance(estimator, TorchCritic):
        config, arrays = estimator.state(name)
        return {"type": "torch_critic", **config}, arrays
    if isinstance(estimator, Estimator):
        config, arrays = embed(estimator, name)
        return {"type": "estimator", **config}, arrays
    return {"type": "code", "class": type(estimator).__qualname__}, {}


def estimator_from_state(config: dict[str, Any] | None, arrays: dict[str, np.ndarray], name: str,
                         given: Any = None, features: Callable[[Any], np.ndarray] | None = None) -> Any:
    """Inverse of :func:`estimator_state`; ``given`` (code passed to ``load``) replaces the saved estimator.

    An estimator saved as code (``type == "code"``) needs ``given``; a ``Linear``
    :mod:`options.core.values` estimator needs its ``features`` again.
    """
    if given is not None:
        return given
    if config is None:
        return None
    if config["type"] == "torch_critic":
        return TorchCritic.from_state(config, arrays, name)
    if not isinstance(config, dict):
        raise checkpoint.CheckpointError(f"the {name} config must be an object or null")
    if config["type"] == "estimator":
        return embedded(Estimator.registry, config, arrays, name, features=features)
    if config["type"] == "code":
        raise ValueError(f"the {name} was a {config['class']} (code, not saved): pass it again as {name}=")
    raise ValueError(f"unknown {name} type {config['type']!r}")
