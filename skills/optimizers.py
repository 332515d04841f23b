"""Black-box optimisers with an ask/tell interface and a ``minimize``/``maximize`` driver.

Every optimiser *minimises*: ``X = opt.ask()`` returns a population ``(N, d)``,
``opt.tell(X, f)`` takes their values (non-finite values rank last).  The driver
evaluates each population — in one call when the task offers a batch function
(``batch(X) -> (N,)``, e.g. a vectorised rollout), else in a process pool
(``workers > 1``) or one by one — and records every evaluation in a
:class:`History`, so "episodes to solve" counts every evaluated episode.

Optimisers (``sigma`` may be a vector: pass a skill's ``param_scale()`` times a step):

* :class:`LectureES` — the course's elite Gaussian ES, exactly: sample
  ``x_i = μ + σ²·y_i`` (``form="slide"``, as written on the slide) or
  ``x_i = μ + σ·y_i`` (``form="sigma"``, the corrected form), ``y_i ~ N(0, I)``;
  keep the λ best; ``σ² ← mean_elites (x − μ_old)²``; ``μ ← mean(elites)``.  In the
  slide form the sampling spread is the *variance*, so the spread of the next
  population is the square of this one's (after normalisation by the elite
  scatter): it collapses when below 1 and overflows when above — it never solves
  the particle task (see the tests and ``benchmarks/bench_es.py``).
* :class:`CEM` — cross-entropy method: ``x = μ + σ·y``; ``μ ← (1−α)μ + α·mean(E)``,
  ``σ² ← (1−α)σ² + α·mean_E (x − μ_old)² + ε²`` over the elites ``E`` (the scatter about
  the *old* mean, as in the lecture's ES: the scatter about the elites' own mean
  collapses before a slope is descended, e.g. 0.4 left of a 4-D sphere after 3000 evals).
* :class:`OnePlusOneES` — (1+1)-ES with the 1/5 success rule,
  ``σ ← σ·exp((1[success] − 1/5)/(1 + d/2))``.
* :class:`CMAES` — CMA-ES from the ``cma`` package (same seed → same samples as
  ``cma.CMAEvolutionStrategy`` run directly); ``surrogate=True`` is lq-CMA-ES, which
  evaluates only the population members its quadratic model needs.
* :class:`FiniteDifference` — regression gradient ``g = (ΘΘᵀ + λI)⁻¹ΘΔJ`` from the
  perturbations ``Θ = [δθ_1 … δθ_n]`` and ``ΔJ_i = J(θ + δθ_i) − J(θ)``; ``θ ← θ − η·g``.

Bayesian optimisation with the same interface is :class:`skills.bayesopt.BayesOpt`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from tqdm.auto import tqdm

from worlds.validation import LIMITS, Pair, choice, declare, flag, integer, optional, real


def _vector(value, d: int, name: str) -> np.ndarray:
    v = np.broadcast_to(np.asarray(value, dtype=float), (d,)).copy()
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return v


def _values(X: np.ndarray, f) -> np.ndarray:
    f = np.asarray(f, dtype=float).ravel()
    if f.shape[0] != X.shape[0]:
        raise ValueError(f"tell got {f.shape[0]} values for a population of {X.shape[0]}")
    return np.where(np.isfinite(f), f, np.inf)


class Optimizer:
    """Base class: ``ask() -> (N, d)``, ``tell(X, f)``; tracks the best evaluated point."""

    def __init__(self, x0, seed: int | None = None):
        self.x0 = np.asarray(x0, dtype=float).ravel()
        if self.x0.size == 0 or not np.all(np.isfinite(self.x0)):
            raise ValueError(f"x0 must be a non-empty finite vector, got {x0!r}")
        self.dim = self.x0.size
        self.rng = np.random.default_rng(seed)
        self.best_x = self.x0.copy()
        self.best_f = math.inf

    @property
    def mean(self) -> np.ndarray:
        """The current search point."""
        raise NotImplementedError

    def ask(self) -> np.ndarray:
        raise NotImplementedError

    def tell(self, X: np.ndarray, f) -> None:
        X = np.asarray(X, dtype=float)
        f = _values(X, f)
        i = int(np.argmin(f))
        if f[i] < self.best_f:
            self.best_f, self.best_x = float(f[i]), X[i].copy()
        self._update(X, f)

    def _update(self, X: np.ndarray, f: np.ndarray) -> None:
        raise NotImplementedError

    def step(self, evaluate: Callable[[np.ndarray], np.ndarray]) -> None:
        """One iteration: ``X = ask()``, ``tell(X, evaluate(X))`` (surrogate methods evaluate only some points)."""
        X = np.atleast_2d(self.ask())
        self.tell(X, evaluate(X))

    def stop(self) -> bool:
        return False


class LectureES(Optimizer):
    """The lecture's elite ES (``form="slide"``: ``x = μ + σ²·y``; ``form="sigma"``: ``x = μ + σ·y``).

    ``var`` holds σ² (initially ``sigma**2``); after each ``tell``
    ``var ← mean over the λ elites of (x − μ_old)²`` and ``μ ← mean(elites)``.
    """

    @declare(Pair("n_elite", "popsize"), popsize=integer(ge=1, le=LIMITS["size"]), n_elite=integer(ge=1),
             form=choice("slide", "sigma"), seed=optional(integer(ge=0)))
    def __init__(self, x0, sigma=1.0, popsize: int = 20, n_elite: int = 5, form: str = "slide",
                 seed: int | None = None):
        super().__init__(x0, seed)
        if form not in ("slide", "sigma"):
            raise ValueError(f"form must be 'slide' (x = μ + σ²·y) or 'sigma' (x = μ + σ·y), got {form!r}")
        if not 1 <= n_elite <= popsize:
            raise ValueError(f"need 1 ≤ n_elite ≤ popsize, got n_elite={n_elite}, popsize={popsize}")
        self.form, self.popsize, self.n_elite = form, int(popsize), int(n_elite)
        self._mean = self.x0.copy()
        self.var = _vector(sigma, self.dim, "sigma") ** 2

    @property
    def mean(self):
        return self._mean.copy()

    def spread(self) -> np.ndarray:
        """The factor multiplying ``y`` in the sampling: σ² (slide) or σ (corrected)."""
        return self.var if self.form == "slide" else np.sqrt(self.var)

    def ask(self):
        y = self.rng.standard_normal((self.popsize, self.dim))
        with np.errstate(over="ignore", invalid="ignore"):
            return self._mean + self.spread() * y

    def _update(self, X, f):
        elites = X[np.argsort(f, kind="stable")[: self.n_elite]]
        with np.errstate(over="ignore", invalid="ignore"):
            self.var = np.mean((elites - self._mean) ** 2, axis=0)
        self._mean = elites.mean(axis=0)

    def stop(self):
        return not np.all(np.isfinite(self.var)) or not np.all(np.isfinite(self._mean))


class CEM(Optimizer):
    """Cross-entropy method with smoothing ``alpha`` and extra noise ``extra_std`` (times ``decay`` per iteration)."""

    @declare(popsize=integer(ge=1, le=LIMITS["size"]), n_elite=optional(integer(ge=1)), alpha=real(gt=0, le=1),
             decay=real(ge=0, le=1), seed=optional(integer(ge=0)))
    def __init__(self, x0, sigma=1.0, popsize: int = 20, n_elite: int | None = None, alpha: float = 1.0,
                 extra_std=0.0, decay: float = 0.9, seed: int | None = None):
        super().__init__(x0, seed)
        self.popsize = int(popsize)
        self.n_elite = int(n_elite) if n_elite is not None else max(2, self.popsize // 4)
        if not 1 <= self.n_elite <= self.popsize:
            raise ValueError(f"need 1 ≤ n_elite ≤ popsize, got n_elite={self.n_elite}, popsize={popsize}")
        if not 0 < alpha <= 1:
            raise ValueError(f"alpha must lie in (0, 1], got {alpha}")
        self.alpha, self.decay = float(alpha), float(decay)
        self._mean = self.x0.copy()
        self.std = _vector(sigma, self.dim, "sigma")
        self.extra = np.broadcast_to(np.asarray(extra_std, dtype=float), (self.dim,)).copy()

    @property
    def mean(self):
        return self._mean.copy()

    def ask(self):
        return self._mean + self.std * self.rng.standard_normal((self.popsize, self.dim))

    def _update(self, X, f):
        elites = X[np.argsort(f, kind="stable")[: self.n_elite]]
        a = self.alpha
        self.std = np.sqrt((1 - a) * self.std ** 2 + a * np.mean((elites - self._mean) ** 2, axis=0)
                           + self.extra ** 2)
        self._mean = (1 - a) * self._mean + a * elites.mean(axis=0)
        self.extra = self.extra * self.decay


class OnePlusOneES(Optimizer):
    """(1+1)-ES: ``x' = x + σ·s⊙y``; keep ``x'`` if ``f(x') ≤ f(x)``; ``σ ← σ·exp((success − 1/5)/(1 + d/2))``.

    The first ask evaluates ``x0`` itself.  ``scale`` is the per-parameter shape ``s``.
    """

    @declare(sigma=real(gt=0), seed=optional(integer(ge=0)))
    def __init__(self, x0, sigma: float = 1.0, scale=1.0, seed: int | None = None):
        super().__init__(x0, seed)
        if not (sigma > 0 and math.isfinite(sigma)):
            raise ValueError(f"sigma must be positive and finite, got {sigma}")
        self.sigma = float(sigma)
        self.scale = _vector(scale, self.dim, "scale")
        self.x, self.fx = self.x0.copy(), None
        self.damping = 1.0 + self.dim / 2.0

    @property
    def mean(self):
        return self.x.copy()

    def ask(self):
        if self.fx is None:
            return self.x[None].copy()
        return (self.x + self.sigma * self.scale * self.rng.standard_normal(self.dim))[None]

    def _update(self, X, f):
        if self.fx is None:
            self.fx = float(f[0])
            return
        success = f[0] <= self.fx
        if success:
            self.x, self.fx = X[0].copy(), float(f[0])
        self.sigma *= math.exp((float(success) - 0.2) / self.damping)

    def stop(self):
        """The step has collapsed: no candidate can differ from ``x`` any more."""
        return bool(np.all(self.sigma * self.scale <= 1e-12 * np.maximum(np.abs(self.x), 1.0)))


class CMAES(Optimizer):
    """CMA-ES of the ``cma`` package: ``cma.CMAEvolutionStrategy(x0, sigma0, {popsize, seed, CMA_stds})``.

    ``surrogate=True`` gives lq-CMA-ES (Hansen 2019): each population is ranked by
    ``cma.fitness_models.SurrogatePopulation``, a linear-quadratic model of all true
    evaluations so far, which evaluates only as many population members as it needs
    for a trustworthy ranking (Kendall τ), and the model's optimum is injected into
    the next population.  ``surrogate_settings`` overrides fields of
    ``SurrogatePopulation.settings`` (e.g. ``{"tau_truth_threshold": 0.7}``: accept a
    model ranking at a lower Kendall τ, i.e. evaluate fewer points per population).
    Use it through :func:`minimize` (which calls :meth:`step`).
    """

    @declare(sigma0=real(gt=0), popsize=optional(integer(ge=2, le=LIMITS["size"])), seed=optional(integer(ge=0)),
             surrogate=flag())
    def __init__(self, x0, sigma0: float = 1.0, popsize: int | None = None, scale=None, seed: int | None = None,
                 options: dict | None = None, surrogate: bool = False,
                 surrogate_settings: dict | None = None):
        import cma

        super().__init__(x0, seed)
        opts = {"verbose": -9, **(options or {})}
        if popsize is not None:
            opts["popsize"] = popsize
        if seed is not None:
            opts["seed"] = seed
        if scale is not None:
            opts["CMA_stds"] = list(_vector(scale, self.dim, "scale"))
        self.es = cma.CMAEvolutionStrategy(self.x0.tolist(), float(sigma0), opts)
        self.popsize = self.es.popsize
        self.surrogate = surrogate
        self._evaluate: Callable[[np.ndarray], np.ndarray] | None = None
        self._model = cma.fitness_models.SurrogatePopulation(self._true_value) if surrogate else None
        for name, value in (surrogate_settings or {}).items():
            if self._model is None or not hasattr(self._model.settings, name):
                raise ValueError(f"surrogate_settings: {name!r} is not a SurrogatePopulation setting "
                                 f"(or surrogate is off)")
            setattr(self._model.settings, name, value)

    def _true_value(self, x) -> float:
        v = float(self._evaluate(np.asarray(x, dtype=float)[None])[0])
        if v < self.best_f:
            self.best_f, self.best_x = v, np.asarray(x, dtype=float).copy()
        return v if math.isfinite(v) else 1e300

    def step(self, evaluate):
        if not self.surrogate:
            return super().step(evaluate)
        self._evaluate = evaluate
        X = self.es.ask()
        self.es.tell(X, self._model(X))
        self.es.inject([self._model.model.xopt])

    @property
    def mean(self):
        return np.asarray(self.es.mean, dtype=float).copy()

    def ask(self):
        return np.asarray(self.es.ask(), dtype=float)

    def _update(self, X, f):
        self.es.tell(list(X), [float(v) if math.isfinite(v) else 1e300 for v in f])

    def stop(self):
        return bool(self.es.stop())


class FiniteDifference(Optimizer):
    """Finite-difference gradient descent: ``g = (ΘΘᵀ + λI)⁻¹ΘΔJ``, ``θ ← θ − η·g``.

    Each ask returns ``θ`` followed by ``n_perturb`` points ``θ + δθ_i``,
    ``δθ_i ~ N(0, diag(delta²))``.  ``normalize=True`` steps ``η·delta⊙g/‖delta⊙g‖``.
    """

    @declare(step_size=real(gt=0), n_perturb=optional(integer(ge=1, le=LIMITS["size"])), lam=real(ge=0),
             normalize=flag(), seed=optional(integer(ge=0)))
    def __init__(self, x0, step_size: float = 0.1, delta=0.1, n_perturb: int | None = None, lam: float = 1e-8,
                 normalize: bool = False, seed: int | None = None):
        super().__init__(x0, seed)
        self.step_size, self.lam, self.normalize = step_size, lam, normalize
        self.delta = _vector(delta, self.dim, "delta")
        self.n_perturb = n_perturb if n_perturb is not None else 2 * self.dim
        self.x = self.x0.copy()
        self.gradient = np.zeros(self.dim)

    @property
    def mean(self):
        return self.x.copy()

    def ask(self):
        self._theta = self.delta * self.rng.standard_normal((self.n_perturb, self.dim))
        return np.vstack([self.x, self.x + self._theta])

    @staticmethod
    def estimate(theta: np.ndarray, dJ: np.ndarray, lam: float) -> np.ndarray:
        """``(ΘΘᵀ + λI)⁻¹ΘΔJ`` with the perturbations as the rows of ``theta`` (so ``Θ = thetaᵀ``)."""
        T = theta.T
        return np.linalg.solve(T @ T.T + lam * np.eye(T.shape[0]), T @ dJ)

    def _update(self, X, f):
        if not math.isfinite(f[0]):
            raise ValueError("FiniteDifference: the objective is not finite at the current point")
        dJ = np.where(np.isfinite(f[1:]), f[1:], f[0]) - f[0]
        self.gradient = self.estimate(self._theta, dJ, self.lam)
        step = self.gradient
        if self.normalize:
            g = self.delta * step
            norm = np.linalg.norm(g)
            step = g / norm if norm > 0 else g
        self.x = self.x - self.step_size * step


@dataclass
class History:
    """Every evaluation in order (``values``, in the caller's sign) and the search point per iteration."""

    values: list[float] = field(default_factory=list)
    points: list[np.ndarray] = field(default_factory=list)
    means: list[np.ndarray] = field(default_factory=list)
    iteration_ends: list[int] = field(default_factory=list)

    @property
    def n_evals(self) -> int:
        return len(self.values)

    def best_so_far(self, maximize: bool = False) -> np.ndarray:
        v = np.asarray(self.values, dtype=float)
        v = np.where(np.isfinite(v), v, -np.inf if maximize else np.inf)
        return np.maximum.accumulate(v) if maximize else np.minimum.accumulate(v)

    def evals_to_reach(self, target: float, maximize: bool = False) -> int | None:
        """1-based index of the first evaluation at least as good as ``target`` (None if never)."""
        v = np.asarray(self.values, dtype=float)
        hit = np.flatnonzero(v >= target if maximize else v <= target)
        return int(hit[0]) + 1 if hit.size else None


@dataclass
class Result:
    x: np.ndarray
    """Best evaluated point."""
    value: float
    """Its value (in the caller's sign: a return for :func:`maximize`)."""
    mean: np.ndarray
    """The optimiser's final search point."""
    history: History
    n_evals: int
    solved_at: int | None
    """1-based evaluation index at which ``target`` was first reached (None if never or no target)."""


def _evaluate(X: np.ndarray, f, batch, pool) -> np.ndarray:
    if batch is not None:
        values = np.asarray(batch(X), dtype=float).ravel()
        if values.shape[0] != X.shape[0]:
            raise ValueError(f"batch function returned {values.shape[0]} values for {X.shape[0]} points")
        return values
    if f is None:
        raise ValueError("need an objective f or a batch function")
    if pool is not None:
        return np.fromiter(pool.map(f, list(X)), dtype=float, count=X.shape[0])
    return np.array([float(f(x)) for x in X])


def minimize(f: Callable[[np.ndarray], float] | None, opt: Optimizer, max_evals: int | None = None,
             max_iter: int | None = None, batch: Callable[[np.ndarray], np.ndarray] | None = None,
             target: float | None = None, workers: int = 0, progress: bool = True,
             callback: Callable[[Optimizer, History], bool | None] | None = None, _sign: float = 1.0) -> Result:
    """Run ``opt`` on ``f`` until ``max_evals`` evaluations, ``max_iter`` iterations, ``target`` or ``opt.stop()``.

    ``batch(X) -> (N,)`` evaluates a whole population at once (preferred when the
    task is vectorised); otherwise ``workers > 1`` evaluates in a process pool
    (``f`` must then be picklable), else one by one.  A ``callback`` returning
    ``True`` stops the run.  Every evaluation is recorded in the history.
    """
    if max_evals is None and max_iter is None and target is None:
        raise ValueError("give max_evals, max_iter or target (otherwise the run never ends)")
    history = History()
    solved_at = None
    pool = ProcessPoolExecutor(workers) if workers and workers > 1 and batch is None else None
    bar = tqdm(total=max_evals if max_evals is not None else max_iter, disable=not progress,
               unit="eval" if max_evals is not None else "iter", leave=False)
    try:
        it = 0
        while (max_iter is None or it < max_iter) and (max_evals is None or history.n_evals < max_evals):
            if opt.stop():
                break
            n_before = history.n_evals

            def evaluate(X):
                X = np.atleast_2d(np.asarray(X, dtype=float))
                values = _evaluate(X, f, batch, pool)
                history.values.extend((_sign * values).tolist())
                history.points.extend(list(X))
                return values

            opt.step(evaluate)
            history.means.append(opt.mean)
            history.iteration_ends.append(history.n_evals)
            it += 1
            bar.update(history.n_evals - n_before if max_evals is not None else 1)
            bar.set_postfix(best=_sign * opt.best_f)
            if target is not None:
                v = _sign * np.asarray(history.values[n_before:], dtype=float)
                hit = np.flatnonzero(v <= target)
                if hit.size:
                    solved_at = n_before + int(hit[0]) + 1
                    break
            if callback is not None and callback(opt, history):
                break
    finally:
        bar.close()
        if pool is not None:
            pool.shutdown()
    return Result(opt.best_x.copy(), _sign * opt.best_f, opt.mean, history, history.n_evals, solved_at)


class _Negated:
    def __init__(self, fn):
        self.fn = fn

    def __call__(self, x):
        return -np.asarray(self.fn(x), dtype=float)


def maximize(f: Callable[[np.ndarray], float] | None, opt: Optimizer, max_evals: int | None = None,
             max_iter: int | None = None, batch: Callable[[np.ndarray], np.ndarray] | None = None,
             target: float | None = None, workers: int = 0, progress: bool = True,
             callback: Callable[[Optimizer, History], bool | None] | None = None) -> Result:
    """:func:`minimize` of ``−f``; values, history and ``target`` are in the caller's (maximised) sign."""
    return minimize(None if f is None else _Negated(f), opt, max_evals, max_iter,
                    None if batch is None else _Negated(batch), None if target is None else -target,
                    workers, progress, callback, _sign=-1.0)


__all__ = ["Optimizer", "LectureES", "CEM", "OnePlusOneES", "CMAES", "FiniteDifference",
           "History", "Result", "minimize", "maximize"]
