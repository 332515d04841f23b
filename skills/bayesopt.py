"""Bayesian optimisation (botorch) with a trust region, for micro-data policy search.

:class:`BayesOpt` minimises a deterministic black box on a declared box
``bounds = (low, high)`` through the ask/tell interface of
:class:`skills.optimizers.Optimizer`:

1. inputs are scaled to the unit cube, ``u = (x − low) / (high − low)``;
2. the first ask returns an ``n_init``-point scrambled Sobol design;
3. each later ask fits a GP to the standardised values ``y = (f − mean f) / std f``
   (optionally after the output warping ``f ← log(f − min f + (max f − min f))``) and
   returns the maximiser of log expected improvement (Ament et al. 2023, "Unexpected
   Improvements to Expected Improvement for Bayesian Optimization")
   ``LogEI(u) = log E[max(y − y_best, 0)]``, found by ``optimize_acqf`` (multi-start
   L-BFGS-B from the best of ``raw_samples`` quasi-random points) inside the trust region.

The GP (Rasmussen & Williams 2006, "Gaussian Processes for Machine Learning") has a
Matérn-ν kernel (ν = 3/2 by default) with one length-scale per input, each with botorch's
dimension-scaled prior ``ℓ ~ LogNormal(√2 + log(d)/2, √3)`` (Hvarfner et al. 2024,
"Vanilla Bayesian Optimization Performs Great in High Dimensions"), ``ℓ ≥ 0.025``, and a
*fixed* observation-noise variance ``noise`` (in standardised units; the objective is
deterministic).  The trust region is TuRBO-1's (Eriksson et al. 2019, "Scalable Global
Optimization via Local Bayesian Optimization"): a box of side ``L·ℓ_i / (Π ℓ_j)^{1/d}``
centred on the best point, doubled after ``success_tol`` consecutive improvements
(a value below ``best − 10⁻³·|best|``, TuRBO's rule), halved after ``failure_tol``
consecutive failures, and re-opened to ``length_init`` once it falls below ``length_min``.

Why the earlier set-ups fail on the structured particle task (6 parameters; solved
= return ≥ −57.615, 2.7 below the best known −54.871).  The return is a cone in the
target (about 150 return units per unit of target error: the target must lie within
≈ 0.015 of (2, 2)) and nearly flat along a ridge of the gains (adding 1 to all four
log-gains at the optimum costs 1.9), while a poor policy scores −100 … −1000, so the
returns of a design spread with a standard deviation of 200–250.  Measured:

* the earlier :class:`BayesOpt` (box ±3, RBF kernel, *learned* noise; seeds 1, 2):
  after 20 and 40 episodes its fitted noise variance is 1.6·10⁻³ … 1.7·10⁻² of the
  standardised variance, a noise standard deviation of 9.7–26.6 return units — 4 to 10
  times the 2.7-unit margin, so the GP explains the cone's tip as noise and expected
  improvement cannot tell the tip from its flanks (best −105 and −138 after 40 episodes);
* plain botorch (bounds ±4 on the log-gains, [0, 4] on the target, 8 Sobol points,
  standardised outcomes, RBF, learned noise, LogEI over the whole box; seeds 1–3,
  60 episodes): seed 1 at −75.4 after 40 episodes; with the warping
  ``log(f − min f + 10⁻³·range)`` −98 … −112 (it turns the cone's tip into a spike);
* the same with the trust region: −60, −73, −66 (the region closes in, but the learned
  noise blurs the tip); Matérn-3/2 instead of RBF: −60, −62, −59;
* Matérn-3/2, trust region and fixed noise 10⁻⁶ (8-point design; seeds 1–4, 60
  episodes): two of four seeds solve (53 and 54 episodes), the others reach −58.2 and
  −65.9.  Variants on seeds 1–4: Matérn-5/2 solves 2 (50, 53 episodes), the mild log warp
  of :func:`warp_values` 1 (59), ``length_init = 0.4`` 0 (best −64 … −226),
  ``failure_tol = 2`` 0 (−60 … −69), 10 restarts from 1024 raw samples 0 (−59 … −83);
* design size (seeds 1–10, 100 episodes): 8 Sobol points solve 6 seeds (median 90.5
  episodes, unsolved counted as 101), 4 points solve 8 (median 69.5) — the global model
  of a design is of little use for a cone this narrow, and the sooner the trust region
  starts the better; Matérn-5/2 with 8 points solves 6 (median 91.5; two seeds stay at
  −146 and −150).  The defaults are Matérn-3/2, fixed noise, trust region, 4 points.

Fixing the noise small is the change that first made seeds solve (it lets the model
resolve the tip); the trust region brings the samples close enough to the tip.  With
the defaults, in the box above and 100 episodes, 8 of seeds 1–10 solve (30 … 86
episodes, median 69.5 counting the two unsolved seeds, at −58.3 and −58.4, as 101);
lq-CMA-ES needs 69 … 147 (median 95.5) in the same run (``benchmarks/_microdata_bo.py``).
These seeds also chose the design size; on the held-out seeds 11–20 the defaults solve
8 of 10 as well (40 … 86 episodes, median 58.0).
A median of 30 episodes is out of reach: the early episodes search the box before the
region is small enough to resolve a 0.015-wide tip (8-point design, seed 3: best −135
after 20 episodes, −67 after 30, −59 after 60).  On the 2-D Branin function
(minimum 0.397887) the defaults reach within 0.05 of the minimum in 30 evaluations on
10 of seeds 0–9 (median 12 evaluations; ``tests/test_bayesopt.py`` requires 9 of 10).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from worlds.validation import declare_fields

from .optimizers import Optimizer

WARPS = ("none", "log")
NUS = (0.5, 1.5, 2.5)


@declare_fields()
@dataclass(frozen=True)
class BayesOptConfig:
    """Settings of :class:`BayesOpt` (see the module docstring for what each does)."""

    n_init: int | None = None
    """Size of the initial Sobol design (default 4)."""
    include_x0: bool = False
    """Replace the design's first point by ``x0``."""
    nu: float = 1.5
    """Smoothness of the Matérn kernel: 0.5, 1.5 or 2.5."""
    noise: float = 1e-6
    """Fixed observation-noise variance of the GP, in standardised units."""
    warp: str = "none"
    """Output warping before standardisation: ``"none"`` or ``"log"``."""
    trust_region: bool = True
    length_init: float = 0.8
    length_min: float = 0.5 ** 7
    length_max: float = 1.6
    success_tol: int = 3
    failure_tol: int = 3
    num_restarts: int = 4
    raw_samples: int = 256

    def __post_init__(self):
        if self.n_init is not None and (isinstance(self.n_init, bool) or not isinstance(self.n_init, int)
                                        or self.n_init < 2):
            raise ValueError(f"n_init must be an integer ≥ 2 (the values are standardised), got {self.n_init!r}")
        if self.nu not in NUS:
            raise ValueError(f"nu must be one of {NUS}, got {self.nu!r}")
        if not (self.noise > 0 and math.isfinite(self.noise)):
            raise ValueError(f"noise must be positive and finite, got {self.noise!r}")
        if self.warp not in WARPS:
            raise ValueError(f"warp must be one of {WARPS}, got {self.warp!r}")
        if not 0 < self.length_min <= self.length_init <= self.length_max:
            raise ValueError(f"need 0 < length_min ≤ length_init ≤ length_max, got {self.length_min}, "
                             f"{self.length_init}, {self.length_max}")
        for name in ("success_tol", "failure_tol", "num_restarts", "raw_samples"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be ≥ 1, got {getattr(self, name)!r}")


def check_bounds(bounds) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` as two finite float vectors of one shape with ``high > low``; else ``ValueError``."""
    try:
        low, high = (np.asarray(b, dtype=float).ravel() for b in bounds)
    except (TypeError, ValueError) as err:
        raise ValueError(f"bounds must be a pair (low, high) of real vectors, got {bounds!r}") from err
    if (low.size == 0 or low.shape != high.shape or not np.all(np.isfinite(low)) or not np.all(np.isfinite(high))
            or not np.all(high > low)):
        raise ValueError(f"bounds must be (low, high) of one shape, finite, with high > low, got {bounds!r}")
    return low, high


def warp_values(f: np.ndarray, warp: str) -> np.ndarray:
    """Standardised (optionally log-warped) values: ``f ← log(f − min f + (max f − min f))`` for ``"log"``."""
    if warp == "log":
        spread = f.max() - f.min()
        f = np.log(f - f.min() + (spread if spread > 0 else 1.0))
    sd = f.std()
    return (f - f.mean()) / (sd if sd > 0 else 1.0)


class BayesOpt(Optimizer):
    """Bayesian optimisation in ``bounds = (low, high)``: Sobol design, then one LogEI point per ask.

    ``config`` is a :class:`BayesOptConfig`; ``seed`` fixes the design and the
    acquisition optimiser's starts (same seed → same asks).
    """

    def __init__(self, bounds, x0=None, config: BayesOptConfig | None = None, seed: int | None = None):
        low, high = check_bounds(bounds)
        super().__init__(x0 if x0 is not None else (low + high) / 2, seed)
        if self.x0.shape != low.shape:
            raise ValueError(f"x0 has {self.x0.size} entries, bounds {low.size}")
        if np.any(self.x0 < low) or np.any(self.x0 > high):
            raise ValueError(f"x0 must lie within bounds, got {self.x0} outside [{low}, {high}]")
        self.low, self.high = low, high
        self.config = config if config is not None else BayesOptConfig()
        self.n_init = self.config.n_init if self.config.n_init is not None else 4
        self.seed = 0 if seed is None else int(seed)
        self.U = np.zeros((0, self.dim))
        self.f = np.zeros(0)
        self.length = self.config.length_init
        self.successes = self.failures = 0
        self.lengthscales = np.ones(self.dim)

    @property
    def mean(self) -> np.ndarray:
        return self.best_x.copy()

    def to_unit(self, X: np.ndarray) -> np.ndarray:
        """``u = (x − low) / (high − low)``; points outside the bounds raise ``ValueError``."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.shape[1] != self.dim:
            raise ValueError(f"X must have {self.dim} columns, got shape {X.shape}")
        U = (X - self.low) / (self.high - self.low)
        if not np.all(np.isfinite(U)) or np.any(U < -1e-12) or np.any(U > 1 + 1e-12):
            raise ValueError(f"X must lie within bounds [{self.low}, {self.high}], got {X}")
        return np.clip(U, 0.0, 1.0)

    def from_unit(self, U: np.ndarray) -> np.ndarray:
        """``x = low + (high − low)·u``."""
        return self.low + (self.high - self.low) * U

    def _design(self) -> np.ndarray:
        from torch.quasirandom import SobolEngine

        U = SobolEngine(self.dim, scramble=True, seed=self.seed).draw(self.n_init).double().numpy()
        if self.config.include_x0:
            U[0] = self.to_unit(self.x0)[0]
        return self.from_unit(U)

    def _model(self, U, y):
        import torch
        from botorch.fit import fit_gpytorch_mll
        from botorch.models import SingleTaskGP
        from gpytorch.constraints import GreaterThan
        from gpytorch.kernels import MaternKernel
        from gpytorch.mlls import ExactMarginalLogLikelihood
        from gpytorch.priors import LogNormalPrior

        loc, scale = math.sqrt(2) + math.log(self.dim) / 2, math.sqrt(3)
        kernel = MaternKernel(nu=self.config.nu, ard_num_dims=self.dim,
                              lengthscale_prior=LogNormalPrior(loc, scale),
                              lengthscale_constraint=GreaterThan(2.5e-2, transform=None,
                                                                 initial_value=math.exp(loc - scale ** 2)))
        Y = torch.as_tensor(y[:, None])
        model = SingleTaskGP(torch.as_tensor(U), Y, train_Yvar=torch.full_like(Y, self.config.noise),
                             covar_module=kernel, outcome_transform=None)
        fit_gpytorch_mll(ExactMarginalLogLikelihood(model.likelihood, model))
        return model

    def region(self) -> np.ndarray:
        """Trust region ``[c − w·L/2, c + w·L/2] ∩ [0, 1]`` (``w = ℓ / (Π ℓ)^{1/d}``) as ``(low, high)`` rows."""
        if not self.config.trust_region:
            return np.stack([np.zeros(self.dim), np.ones(self.dim)])
        c = self.to_unit(self.best_x)[0]
        w = self.lengthscales / np.exp(np.mean(np.log(self.lengthscales)))
        return np.stack([np.clip(c - w * self.length / 2, 0, 1), np.clip(c + w * self.length / 2, 0, 1)])

    def ask(self) -> np.ndarray:
        if self.U.shape[0] == 0:
            return self._design()
        import torch
        from botorch.acquisition import LogExpectedImprovement
        from botorch.optim import optimize_acqf

        finite = np.isfinite(self.f)
        worst = self.f[finite].max() if finite.any() else 0.0
        y = -warp_values(np.where(finite, self.f, worst), self.config.warp)
        with torch.random.fork_rng():
            torch.manual_seed(self.seed * 100_003 + self.U.shape[0])
            model = self._model(self.U, y)
            self.lengthscales = model.covar_module.lengthscale.detach().numpy().ravel().astype(float)
            acq = LogExpectedImprovement(model, best_f=float(y.max()))
            cand, _ = optimize_acqf(acq, bounds=torch.as_tensor(self.region()), q=1,
                                    num_restarts=self.config.num_restarts, raw_samples=self.config.raw_samples)
        return self.from_unit(cand.detach().numpy())

    def tell(self, X: np.ndarray, f) -> None:
        self.to_unit(X)
        super().tell(X, f)

    def _update(self, X, f):
        U = self.to_unit(X)
        if self.f.size and self.config.trust_region:
            best = self.f.min()
            if f.min() < best - 1e-3 * abs(best):
                self.successes, self.failures = self.successes + 1, 0
            else:
                self.successes, self.failures = 0, self.failures + 1
            if self.successes >= self.config.success_tol:
                self.length, self.successes = min(2 * self.length, self.config.length_max), 0
            elif self.failures >= self.config.failure_tol:
                self.length, self.failures = self.length / 2, 0
            if self.length < self.config.length_min:
                self.length = self.config.length_init
        self.U = np.vstack([self.U, U])
        self.f = np.concatenate([self.f, f])


__all__ = ["BayesOpt", "BayesOptConfig", "check_bounds", "warp_values"]
