"""The one JSON line per benchmark figure (`{figure, value, unit, peer, peer_value, ratio}`), shared by every
``benchmarks/bench_*.py``, and the per-seed aggregate keys that go beside a figure's headline value.

:func:`seed_summary` turns per-seed values (or per seed × task) into the interquartile mean with its
95 % stratified-bootstrap interval and, against a peer, the probability of improvement with its interval —
the estimators of Agarwal, Schwarzer, Castro, Courville & Bellemare (2021), "Deep Reinforcement Learning
at the Edge of the Statistical Precipice" (NeurIPS), as :mod:`skillworks.stats` implements them, with
:data:`BOOTSTRAP_REPS` replicates drawn from the fixed seed :data:`BOOTSTRAP_SEED`.
"""

from __future__ import annotations

import json
import math

import numpy as np

from skillworks import stats

BOOTSTRAP_REPS = 2000
"""Stratified-bootstrap replicates behind every ``*_low`` / ``*_high`` key."""
BOOTSTRAP_SEED = 0
"""The resampling seed: the same values give the same interval in every run."""


def _plain(x):
    """numpy scalars → Python numbers (json cannot encode numpy integers)."""
    return x.item() if hasattr(x, "item") else x


def emit(figure: str, value: float, unit: str, peer: str | None = None, peer_value: float | None = None,
         ratio: float | None = None, **extra) -> dict:
    """Print ``{"figure", "value", "unit", "peer", "peer_value", "ratio"}`` (plus ``extra`` keys,
    e.g. ``budget_steps``) on its own line; return it."""
    line = {"figure": figure, "value": _plain(value), "unit": unit, "peer": peer,
            "peer_value": _plain(peer_value), "ratio": _plain(ratio)}
    line.update({key: _plain(v) for key, v in extra.items()})
    print(json.dumps(line), flush=True)
    return line


def _scores(values, cap: float | None, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``values`` as floats ``(n_seeds, n_tasks)`` with every censored run (``None`` or +∞) at ``cap``, and
    the mask of the censored runs."""
    rows = np.asarray(values, dtype=object)
    if rows.ndim == 1:
        rows = rows[:, None]
    if rows.ndim != 2 or rows.size == 0:
        raise ValueError(f"{name} must be a non-empty list of per-seed values (or seeds × tasks), got {values!r}")
    censored = np.vectorize(lambda v: v is None or (isinstance(v, (int, float, np.number)) and v == math.inf),
                            otypes=[bool])(rows)
    if censored.any() and cap is None:
        raise ValueError(f"{name} holds a censored run (None or inf) but no cap to count it at: {values!r}")
    try:
        x = np.where(censored, 0.0, rows).astype(float)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must hold numbers, None or inf, got {values!r}") from None
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} holds a nan or -inf value: {values!r}")
    if cap is not None and not math.isfinite(cap):
        raise ValueError(f"the cap of {name} must be a finite number, got {cap!r}")
    return np.where(censored, cap if cap is not None else 0.0, x), censored


def _iqm_keys(x: np.ndarray, prefix: str) -> dict:
    ci = stats.interval(x, stats.iqm, reps=BOOTSTRAP_REPS, seed=BOOTSTRAP_SEED)
    return {f"{prefix}iqm": round(ci.point, 4), f"{prefix}iqm_low": round(ci.low, 4),
            f"{prefix}iqm_high": round(ci.high, 4), f"{prefix}n": int(x.size)}


def seed_summary(values, peer_values=None, *, higher_is_better: bool = True, cap: float | None = None,
                 peer_cap: float | None = None) -> dict:
    """The aggregate keys of one figure over its seeds, to pass to :func:`emit` as ``**seed_summary(...)``.

    ``values``: one value per seed, or ``(n_seeds, n_tasks)`` (the bootstrap then resamples the seeds of
    each task independently). A censored run — ``None`` or +∞, one that hit its budget — is counted at
    ``cap`` in the IQM (e.g. the budget + 1 episodes). Keys:

    * ``iqm``, ``iqm_low``, ``iqm_high``: the interquartile mean ``trim_mean(x, 0.25)`` of all values
      and its 95 % percentile interval over :data:`BOOTSTRAP_REPS` stratified-bootstrap replicates
      (seed :data:`BOOTSTRAP_SEED`); ``n``: the number of values;
    * with ``peer_values`` (the same tasks): the same four keys prefixed ``peer_``, and
      ``probability_of_improvement`` (``_low``, ``_high``), ``P(ours better than peer)`` =
      ``(1/nm) Σ_ij [x_i better than y_j] + ½ [x_i = y_j]`` per task, averaged over tasks, ours and the
      peer resampled independently. ``higher_is_better=False`` for counts such as episodes to solve.
      In it a censored run of either method is worse than every run that finished and ties with the
      other's censored runs, whatever the two caps.
    """
    x, x_censored = _scores(values, cap, "values")
    out = _iqm_keys(x, "")
    if peer_values is None:
        return out
    y, y_censored = _scores(peer_values, peer_cap, "peer_values")
    if y.shape[1] != x.shape[1]:
        raise ValueError(f"peer_values must cover the same {x.shape[1]} tasks as values, got {y.shape[1]}")
    out.update(_iqm_keys(y, "peer_"))
    sign = 1.0 if higher_is_better else -1.0
    worst = sign * (np.concatenate([x.ravel(), y.ravel()]).min() - 1.0 if higher_is_better
                    else np.concatenate([x.ravel(), y.ravel()]).max() + 1.0)
    poi = stats.improvement_interval(np.where(x_censored, worst, sign * x), np.where(y_censored, worst, sign * y),
                                     reps=BOOTSTRAP_REPS, seed=BOOTSTRAP_SEED)
    out.update(probability_of_improvement=round(poi.point, 4), probability_of_improvement_low=round(poi.low, 4),
               probability_of_improvement_high=round(poi.high, 4))
    return out


def per_seed(values) -> dict:
    """Per-seed values for a benchmark's printed report: ``per_seed``, their ``median`` (a figure's headline
    value where it is defined as the median over seeds) and the :func:`seed_summary` keys."""
    x = [float(v) for v in values]
    return {"per_seed": x, "median": float(np.median(x)), **seed_summary(x)}
