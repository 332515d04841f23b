"""Policies: linear, stable linear (structured), softmax over periodic features, Gaussian and MLP.

Every policy is a :class:`~skills.base.Skill`: a flat parameter vector with a
per-parameter search scale, ``act(obs)``, and versioned ``save``/``load``.

* :class:`LinearPolicy` — ``u = A·s + b`` (numpy).  ``tied=True`` shares one weight
  row over all outputs, ``u = (w·s)·1 + b`` — the lecture's *unstructured* particle
  policy (4 weights + a 2-D bias = 6 parameters).
* :class:`StableLinearPolicy` — the structured policy of the lecture,
  ``A = diag(exp(θ[0:2d]))``, target ``t = (θ[2d:3d], 0)``, ``v_cmd = A(t − s)``,
  ``F = K·(v_cmd[:d] + v_cmd[d:])``; stable for every θ because the gains are positive.
* :class:`SoftmaxPolicy` — ``π(u|s) ∝ exp(θ·φ(s, u))`` over a finite set of controls
  with the lecture's pendulum features (:class:`PeriodicFeatures`).
* :class:`MLPPolicy` (categorical) and :class:`GaussianPolicy` (diagonal Gaussian,
  state-independent log-std) — torch networks for the policy gradients of
  :mod:`skills.gradients`.

The numpy policies also offer ``batch_act(thetas, states)`` — one action per row of a
population of parameter vectors — so black-box optimisers evaluate a population in
one vectorised rollout.  The torch policies (:class:`TorchPolicy`) expose
``distribution(obs)``, ``act(obs, deterministic, mask)`` (a ``bool`` mask over the
actions of a categorical policy: the mode or a sample renormalised over the allowed
actions; continuous policies refuse masks) and ``to_action`` (sampled tensor →
environment action), and save their ``state_dict`` and sampler state as numpy
arrays (never pickle).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from worlds.validation import LIMITS, choice, declare, flag, integer, optional, real, sizes

from options.core.protocol import check_mask

from .base import Skill


def _as_obs(obs: Any, dim: int, who: str) -> np.ndarray:
    s = np.asarray(obs, dtype=float)
    if s.shape[-1:] != (dim,):
        raise ValueError(f"{who} expects observations of size {dim}, got shape {s.shape}")
    return s


class _FlatPolicy(Skill):
    """A numpy policy whose parameters are one flat vector ``_theta`` (``params`` sets it)."""

    def _init_params(self, n: int, params: Sequence[float] | None) -> None:
        self._theta = np.zeros(n)
        if params is not None:
            self.set_params(params)

    def get_params(self) -> np.ndarray:
        return self._theta.copy()

    def set_params(self, theta) -> None:
        self._theta = self.check_params(theta)

    def batch_act(self, thetas: np.ndarray, states: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def act(self, obs) -> np.ndarray:
        return self.batch_act(self._theta[None], np.asarray(obs, dtype=float)[None])[0]


class LinearPolicy(_FlatPolicy):
    """``u = A·s + b`` with ``A`` of shape (act_dim, obs_dim); ``tied``: ``u = (w·s)·1 + b``.

    Parameters are ``A`` (row-major, or ``w`` when tied) followed by ``b``.
    """

    kind = "linear_policy"
    version = 1

    @declare(obs_dim=integer(ge=1, le=LIMITS["width"]), act_dim=integer(ge=1, le=LIMITS["width"]), tied=flag(),
             scale=real(gt=0))
    def __init__(self, obs_dim: int, act_dim: int, tied: bool = False, scale: float = 1.0,
                 params: Sequence[float] | None = None):
        self.obs_dim, self.act_dim, self.tied, self.scale = obs_dim, act_dim, tied, scale
        self._init_params((obs_dim if tied else obs_dim * act_dim) + act_dim, params)

    def param_scale(self) -> np.ndarray:
        return np.full(self._theta.size, self.scale)

    def config(self) -> dict[str, Any]:
        return {"obs_dim": self.obs_dim, "act_dim": self.act_dim, "tied": self.tied, "scale": self.scale}

    def batch_act(self, thetas: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Actions ``(N, act_dim)`` of ``N`` parameter vectors ``thetas (N, P)`` on ``states (N, obs_dim)``."""
        thetas = np.atleast_2d(thetas)
        states = _as_obs(states, self.obs_dim, "LinearPolicy")
        b = thetas[:, -self.act_dim:]
        if self.tied:
            return np.einsum("ni,ni->n", thetas[:, :self.obs_dim], states)[:, None] + b
        A = thetas[:, :-self.act_dim].reshape(-1, self.act_dim, self.obs_dim)
        return np.einsum("nai,ni->na", A, states) + b


class StableLinearPolicy(_FlatPolicy):
    """``v_cmd = diag(exp(θ[:2d]))·(t − s)``, ``t = (θ[2d:3d], 0)``, ``F = K·(v_cmd[:d] + v_cmd[d:])``.

    The state is ``s = (position, velocity)`` of a ``d``-dimensional point; the
    first ``2d`` parameters are log-gains (search scale ``gain_scale``), the last
    ``d`` the target position (search scale ``target_scale``).  Zero parameters
    mean unit gains and a target at the origin.
    """

    kind = "stable_linear_policy"
    version = 1

    @declare(dim=integer(ge=1, le=LIMITS["width"]), gain=real(gt=0), gain_scale=real(gt=0), target_scale=real(gt=0))
    def __init__(self, dim: int = 2, gain: float = 10.0, gain_scale: float = 1.0,
                 target_scale: float = 1.0, params: Sequence[float] | None = None):
        self.dim, self.gain = dim, gain
        self.gain_scale, self.target_scale = gain_scale, target_scale
        self._init_params(3 * self.dim, params)

    def param_scale(self) -> np.ndarray:
        d = self.dim
        return np.concatenate([np.full(2 * d, self.gain_scale), np.full(d, self.target_scale)])

    def config(self) -> dict[str, Any]:
        return {"dim": self.dim, "gain": self.gain, "gain_scale": self.gain_scale, "target_scale": self.target_scale}

    def batch_act(self, thetas: np.ndarray, states: np.ndarray) -> np.ndarray:
        """Forces ``(N, d)`` of ``N`` parameter vectors ``thetas (N, 3d)`` on ``states (N, 2d)``."""
        d = self.dim
        thetas = np.atleast_2d(thetas)
        states = _as_obs(states, 2 * d, "StableLinearPolicy")
        target = np.concatenate([thetas[:, 2 * d:], np.zeros((thetas.shape[0], d))], axis=1)
        v_cmd = np.exp(thetas[:, :2 * d]) * (target - states)
        return self.gain * (v_cmd[:, :d] + v_cmd[:, d:])


class PeriodicFeatures:
    """The lecture's pendulum features ``ψ_{k,l}(θ, ω) = (cos, sin)(k·θ + l·π·ω/ω_max)``, k, l ∈ ``ks``×``ls``.

    ``obs`` is ``(θ, ω)`` (or ``(cos θ, sin θ, ω)``, converted).  Output shape ``(..., 2·|ks|·|ls|)``.
    """

    @declare(ks=sizes(ge=0, le=64), ls=sizes(ge=0, le=64), omega_max=real(gt=0))
    def __init__(self, ks: Sequence[int] = (0, 1, 2), ls: Sequence[int] = (0, 1, 2), omega_max: float = 6.0):
        self.ks, self.ls, self.omega_max = list(ks), list(ls), omega_max
        k, l = np.meshgrid(self.ks, self.ls, indexing="ij")
        self._k = torch.tensor(k.ravel(), dtype=torch.float64)
        self._l = torch.tensor(l.ravel(), dtype=torch.float64)

    @property
    def dim(self) -> int:
        return 2 * len(self.ks) * len(self.ls)

    def config(self) -> dict[str, Any]:
        return {"ks": self.ks, "ls": self.ls, "omega_max": self.omega_max}

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        obs = torch.as_tensor(obs, dtype=torch.float64)
        if obs.shape[-1] == 3:
            theta, omega = torch.atan2(obs[..., 1], obs[..., 0]), obs[..., 2]
        elif obs.shape[-1] == 2:
            theta, omega = obs[..., 0], obs[..., 1]
        else:
            raise ValueError(f"PeriodicFeatures expects (θ, ω) or (cos θ, sin θ, ω), got shape {tuple(obs.shape)}")
        arg = self._k * theta[..., None] + self._l * (math.pi / self.omega_max) * omega[..., None]
        return torch.cat([torch.cos(arg), torch.sin(arg)], dim=-1)


_SAMPLER_STATE = "sampler.generator_state"


class TorchPolicy(Skill):
    """A policy held by a torch module ``self.net``; subclasses define :meth:`distribution`.

    ``act`` samples with the policy's own ``torch.Generator`` (seeded by ``seed``), or
    returns the mode when ``deterministic``.  Parameters are the module's parameters
    flattened (float64 view); ``save`` writes the ``state_dict`` as numpy arrays.
    """

    net: nn.Module

    def __init__(self, seed: int | None = None):
        self.generator = torch.Generator()
        self.generator.manual_seed(0 if seed is None else int(seed))
        self.seed = seed

    def seed_(self, seed: int) -> None:
        """Reseed the action sampler."""
        self.generator.manual_seed(int(seed))

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Distribution:
        raise NotImplementedError

    def sample(self, obs: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """One action per row of ``obs`` drawn with the policy's generator (``mask``: allowed actions)."""
        raise NotImplementedError

    def mode(self, obs: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        """The most probable action per row of ``obs`` (``mask``: among the allowed actions)."""
        raise NotImplementedError

    def check_mask(self, mask: Any) -> torch.Tensor:
        """``mask`` as a bool tensor over the actions; a policy with continuous actions refuses any mask."""
        raise ValueError(f"{type(self).__name__} has continuous actions: an action mask applies only to "
                         "a discrete (categorical) policy")

    def parameters(self):
        return self.net.parameters()

    def act(self, obs, deterministic: bool = False, mask: Any = None):
        """The environment action at ``obs``: sampled, or the mode when ``deterministic``; ``mask`` restricts it.

        A masked sample is drawn from ``π`` renormalised over the allowed actions; a
        masked mode is the most probable allowed action.
        """
        m = None if mask is None else self.check_mask(mask)
        with torch.no_grad():
            o = torch.as_tensor(np.asarray(obs, dtype=float), dtype=torch.float64)
            a = self.mode(o[None], m) if deterministic else self.sample(o[None], m)
        return self.to_action(a[0])

    def to_action(self, a: torch.Tensor):
        """The environment action for one sampled action tensor ``a`` (an array; an ``int`` if categorical)."""
        return a.numpy().copy()

    def get_params(self) -> np.ndarray:
        return nn.utils.parameters_to_vector(self.net.parameters()).detach().numpy().astype(float)

    def set_params(self, theta) -> None:
        theta = self.check_params(theta)
        nn.utils.vector_to_parameters(torch.as_tensor(theta, dtype=torch.float64), self.net.parameters())

    def state_arrays(self) -> dict[str, np.ndarray]:
        """The module's ``state_dict`` and the sampler's generator state (so a loaded policy samples alike)."""
        arrays = {k: v.detach().numpy().copy() for k, v in self.net.state_dict().items()}
        arrays[_SAMPLER_STATE] = self.generator.get_state().numpy().copy()
        return arrays

    def load_state_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        arrays = dict(arrays)
        sampler = arrays.pop(_SAMPLER_STATE, None)
        own = self.net.state_dict()
        if set(arrays) != set(own):
            raise ValueError(f"state arrays {sorted(arrays)} do not match {sorted(own)}")
        for k, v in own.items():
            if tuple(arrays[k].shape) != tuple(v.shape):
                raise ValueError(f"{k} has shape {arrays[k].shape}, expected {tuple(v.shape)}")
            if arrays[k].dtype.kind != "f":
                raise ValueError(f"{k} has dtype {arrays[k].dtype}, expected a real float")
        self.net.load_state_dict({k: torch.as_tensor(a, dtype=torch.float64) for k, a in arrays.items()})
        if sampler is not None:
            want = tuple(self.generator.get_state().shape)
            if sampler.dtype != np.uint8 or tuple(sampler.shape) != want:
                raise ValueError(f"sampler generator state must be uint8 of shape {want}, "
                                 f"got {sampler.dtype} of shape {sampler.shape}")
            self.generator.set_state(torch.from_numpy(np.ascontiguousarray(sampler, dtype=np.uint8)))


def mlp(sizes: Sequence[int], activation: str = "tanh") -> nn.Sequential:
    """A float64 MLP with layer sizes ``sizes`` and ``activation`` between the layers (none after the last)."""
    acts = {"tanh": nn.Tanh, "relu": nn.ReLU}
    if activation not in acts:
        raise ValueError(f"activation must be one of {sorted(acts)}, got {activation!r}")
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(acts[activation]())
    return nn.Sequential(*layers).double()


class _Categorical(TorchPolicy):
    n_actions: int

    def logits(self, obs: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def _masked_logits(self, obs: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
        logits = self.logits(obs)
        return logits if mask is None else logits.masked_fill(~mask, -math.inf)

    def distribution(self, obs):
        return torch.distributions.Categorical(logits=self.logits(obs))

    def check_mask(self, mask):
        return torch.as_tensor(check_mask(mask, self.n_actions, nonempty=True))

    def sample(self, obs, mask=None):
        probs = torch.softmax(self._masked_logits(obs, mask), dim=-1)
        return torch.multinomial(probs, 1, generator=self.generator)[..., 0]

    def mode(self, obs, mask=None):
        return torch.argmax(self._masked_logits(obs, mask), dim=-1)

    def to_action(self, a):
        return int(a)


class MLPPolicy(_Categorical):
    """Categorical policy ``π(a|s) = softmax(MLP(s))_a`` over ``n_actions`` discrete actions."""

    kind = "mlp_policy"
    version = 1

    @declare(obs_dim=integer(ge=1, le=LIMITS["width"]), n_actions=integer(ge=1, le=LIMITS["width"]),
             hidden=sizes(le=LIMITS["width"]), activation=choice("tanh", "relu"), seed=optional(integer(ge=0)))
    def __init__(self, obs_dim: int, n_actions: int, hidden: Sequence[int] = (32,), activation: str = "tanh",
                 seed: int | None = None):
        super().__init__(seed)
        self.obs_dim, self.n_actions, self.hidden, self.activation = int(obs_dim), int(n_actions), list(hidden), activation
        torch.manual_seed(0 if seed is None else int(seed))
        self.net = mlp([self.obs_dim, *self.hidden, self.n_actions], activation)

    def config(self):
        return {"obs_dim": self.obs_dim, "n_actions": self.n_actions, "hidden": self.hidden,
                "activation": self.activation, "seed": self.seed}

    def logits(self, obs):
        return self.net(torch.as_tensor(obs, dtype=torch.float64))


class _Linear(nn.Module):
    def __init__(self, n_in: int, n_out: int):
        super().__init__()
        self.weight = nn.Parameter(torch.zeros(n_out, n_in, dtype=torch.float64))

    def forward(self, x):
        return x @ self.weight.T


class SoftmaxPolicy(_Categorical):
    """``π(u|s) ∝ exp(θ·φ(s, u))`` over ``controls``, ``φ(s, u)_{c,j} = exp(−(u − c)²/(2·var))·ψ_j(s)``.

    ``ψ`` are :class:`PeriodicFeatures`; ``var`` = 0.001 as in the lecture (the
    Gaussian factor is then 1 at ``u = c`` and ≈ 0 at the other controls).  ``act``
    returns the control *index*; ``controls[index]`` is the torque.  Parameters
    start at zero (uniform policy).
    """

    kind = "softmax_policy"
    version = 1

    @declare(var=real(gt=0), seed=optional(integer(ge=0)))
    def __init__(self, controls: Sequence[float] = (-5.0, 0.0, 5.0), ks: Sequence[int] = (0, 1, 2),
                 ls: Sequence[int] = (0, 1, 2), omega_max: float = 6.0, var: float = 0.001,
                 seed: int | None = None):
        super().__init__(seed)
        self.controls = [float(c) for c in controls]
        self.var = float(var)
        self.features = PeriodicFeatures(ks, ls, omega_max)
        c = torch.tensor(self.controls, dtype=torch.float64)
        self._gauss = torch.exp(-(c[:, None] - c[None, :]) ** 2 / (2 * self.var))  # [u, c]
        self.net = _Linear(self.features.dim, len(self.controls))                  # weight [c, j]

    @property
    def n_actions(self) -> int:
        return len(self.controls)

    def config(self):
        return {"controls": self.controls, **self.features.config(), "var": self.var, "seed": self.seed}

    def logits(self, obs):
        """``θ·φ(s, u) = Σ_c exp(−(u − c)²/(2·var)) · θ_c·ψ(s)`` for every control ``u``."""
        return self.net(self.features(obs)) @ self._gauss.T


class GaussianPolicy(TorchPolicy):
    """``a ~ N(μ(s), diag(exp(2·log_std)))`` with ``μ`` an MLP (``hidden=()``: linear) and a state-free ``log_std``."""

    kind = "gaussian_policy"
    version = 1

    @declare(obs_dim=integer(ge=1, le=LIMITS["width"]), act_dim=integer(ge=1, le=LIMITS["width"]),
             hidden=sizes(le=LIMITS["width"]), log_std=real(), activation=choice("tanh", "relu"),
             seed=optional(integer(ge=0)))
    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (32,), log_std: float = 0.0,
                 activation: str = "tanh", seed: int | None = None):
        super().__init__(seed)
        self.obs_dim, self.act_dim, self.hidden = int(obs_dim), int(act_dim), list(hidden)
        self.activation, self.log_std0 = activation, float(log_std)
        torch.manual_seed(0 if seed is None else int(seed))
        self.net = nn.ModuleDict({"mean": mlp([self.obs_dim, *self.hidden, self.act_dim], activation)})
        self.net.log_std = nn.Parameter(torch.full((self.act_dim,), self.log_std0, dtype=torch.float64))

    def config(self):
        return {"obs_dim": self.obs_dim, "act_dim": self.act_dim, "hidden": self.hidden,
                "log_std": self.log_std0, "activation": self.activation, "seed": self.seed}

    def distribution(self, obs):
        mean = self.net["mean"](torch.as_tensor(obs, dtype=torch.float64))
        return torch.distributions.Independent(torch.distributions.Normal(mean, torch.exp(self.net.log_std)), 1)

    def sample(self, obs, mask=None):
        if mask is not None:
            self.check_mask(mask)
        mean = self.net["mean"](obs)
        noise = torch.randn(mean.shape, generator=self.generator, dtype=torch.float64)
        return mean + torch.exp(self.net.log_std) * noise

    def mode(self, obs, mask=None):
        if mask is not None:
            self.check_mask(mask)
        return self.net["mean"](obs)


def particle_unstructured(scale: float = 1.0) -> LinearPolicy:
    """The lecture's unstructured particle policy: ``F = (w·s)·(1, 1) + b`` (6 parameters)."""
    return LinearPolicy(4, 2, tied=True, scale=scale)


def particle_structured(gain_scale: float = 1.0, target_scale: float = 1.0) -> StableLinearPolicy:
    """The lecture's structured particle policy: :class:`StableLinearPolicy` in 2-D with gain ``K = 10``."""
    return StableLinearPolicy(2, 10.0, gain_scale, target_scale)
