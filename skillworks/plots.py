"""Learning curves with a 95% confidence band over seeds, and Markdown summary tables.

The band is the Student-t interval of the mean over ``n`` seeds:
``mean ± t_{0.975, n-1} · s / sqrt(n)`` with ``s`` the sample standard deviation (ddof=1).
With one seed there is no band (the mean is drawn alone).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["mean_ci", "plot_curves", "summary_table"]


def mean_ci(values: np.ndarray, axis: int = 0, level: float = 0.95) -> tuple[np.ndarray, np.ndarray, int]:
    """``(mean, half_width, n)`` of the t-interval over ``axis``; half width is NaN when n < 2."""
    from scipy.special import stdtrit  # the t quantile; scipy.stats costs 4× the import time

    values = np.asarray(values, dtype=float)
    n = values.shape[axis]
    mean = values.mean(axis=axis)
    if n < 2:
        return mean, np.full_like(mean, np.nan), n
    sem = values.std(axis=axis, ddof=1) / np.sqrt(n)
    return mean, stdtrit(n - 1, 0.5 + level / 2) * sem, n


def _as_seeds_by_points(name: str, array: np.ndarray) -> np.ndarray:
    array = np.asarray(array, dtype=float)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] == 0:
        raise ValueError(f"curve {name!r} must be a seeds × points array, got shape {array.shape}")
    return array


def plot_curves(curves: dict[str, np.ndarray], path: str | os.PathLike, xlabel: str = "episode",
                ylabel: str = "value", title: str | None = None, logy: bool = False,
                x: np.ndarray | None = None) -> Path:
    """Draw each ``curves[name]`` (seeds × points) as its mean with a 95% t-band; save a PNG.

    ``x`` gives the abscissa (default ``1..points``); curves may have different numbers of
    points only when ``x`` is not given. Returns the path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not curves:
        raise ValueError("plot_curves needs at least one curve")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    try:
        for name, array in curves.items():
            array = _as_seeds_by_points(name, array)
            mean, half, n = mean_ci(array)
            xs = np.arange(1, array.shape[1] + 1) if x is None else np.asarray(x, dtype=float)
            if xs.shape != mean.shape:
                raise ValueError(f"curve {name!r} has {mean.size} points but x has {xs.size}")
            (line,) = ax.plot(xs, mean, label=f"{name} (n={n})", linewidth=1.5)
            if n >= 2:
                low, high = mean - half, mean + half
                if logy:
                    low = np.where(low > 0, low, np.nan)
                ax.fill_between(xs, low, high, color=line.get_color(), alpha=0.2, linewidth=0)
        if logy:
            ax.set_yscale("log")
            # the lower band edge of a noisy positive curve can dive towards 0: frame the means
            means = np.concatenate([np.asarray(_as_seeds_by_points(k, v)).mean(axis=0) for k, v in curves.items()])
            means = means[means > 0]
            if means.size:
                ax.set_ylim(bottom=means.min() / 2)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        if title:
            ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend(frameon=False)
        fig.tight_layout()
        fig.savefig(path)
    finally:
        plt.close(fig)
    return path


def summary_table(finals: dict[str, np.ndarray], metric: str = "final", digits: int = 3) -> str:
    """Markdown table: one row per variant with ``mean ± 95% CI half width`` and ``n`` seeds.

    NaN entries (e.g. failed seeds) are left out of that variant's statistics.
    """
    if not finals:
        raise ValueError("summary_table needs at least one variant")
    lines = [f"| variant | {metric} (mean ± 95% CI) | n seeds |", "|---|---|---|"]
    for name, values in finals.items():
        values = np.asarray(values, dtype=float).ravel()
        values = values[~np.isnan(values)]
        if values.size == 0:
            cell = "—"
        else:
            mean, half, _ = mean_ci(values)
            cell = f"{float(mean):.{digits}g}" if np.isnan(half) else f"{float(mean):.{digits}g} ± {float(half):.{digits}g}"
        lines.append(f"| {name} | {cell} | {values.size} |")
    return "\n".join(lines) + "\n"
