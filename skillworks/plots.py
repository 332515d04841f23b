"""Learning curves with a 95% confidence band over seeds, and Markdown summary tables (IQM with a
stratified-bootstrap interval).

Curves are smoothed by a trailing moving average (window stated in the y label), with the raw
mean over seeds drawn faint behind; fractions are clipped to [0, 1]; raw metric keys are shown
by their :data:`LABELS`.

The band is the 95 % percentile-bootstrap interval of the mean over ``n`` seeds at every point
(:func:`skillworks.stats.curve_band`: each of :data:`BAND_REPS` replicates resamples whole seeds, so
it is the band of a curve), computed on the smoothed curves. With one seed there is no band (the mean
is drawn alone). :func:`mean_ci` keeps the Student-t interval
``mean ± t_{0.975, n-1} · s / sqrt(n)`` for the tables that report it.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from .stats import curve_band, interval, iqm
from .stats import mean as stats_mean

BAND_REPS = 1000
"""Bootstrap replicates of every curve band (the band's edges move by about 1 % of its width between seeds)."""

__all__ = ["BAND_REPS", "LABELS", "FRACTIONS", "label", "mean_ci", "moving_average", "auto_window", "draw_curves",
           "curves_figure", "plot_curves", "summary_table"]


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


#: Human labels of the raw metric keys that experiments and sweep summaries pass as axis labels.
#: Keys not listed go through :func:`label`'s patterns, then underscores → spaces.
LABELS: dict[str, str] = {
    "steps": "steps per episode",
    "steps_G1": "steps per episode, goal G1",
    "steps_G2": "steps per episode, goal G2",
    "first_steps": "steps in the first episode",
    "final_steps": "steps per episode, last 10% of episodes",
    "rms_error": "RMS error of the value estimate",
    "max_error": "max error of the value estimate",
    "final_rms_error": "RMS error, last 10% of episodes",
    "cleared": "fraction of blocks cleared (greedy evaluation)",
    "cleared_final": "fraction cleared, last evaluation",
    "cleared_before": "fraction cleared before learning",
    "eval_steps": "primitive steps per evaluation episode",
    "eval_steps_final": "primitive steps per evaluation episode, last evaluation",
    "skill_steps": "skill training steps",
    "learn_steps": "high-level learning steps",
    "success": "success rate",
    "returns": "return per episode",
    "return": "return per episode",
    "seconds": "run time (s)",
}

#: Raw keys whose values are fractions in [0, 1] (success rates): clipped, y axis fixed to [0, 1].
FRACTIONS: frozenset[str] = frozenset({"cleared", "cleared_final", "cleared_before", "success", "success_rate"})

# keys with a goal / option-set suffix (the hallway sweep cells): steps_G1_A+H, final_steps_G2
_GOAL_KEY = re.compile(r"^(steps|first_steps|final_steps)_(G\d+)(?:_(.+))?$")


def label(key: str) -> str:
    """The human label of a raw metric key: :data:`LABELS`, then suffix patterns, then ``_`` → space.

    Text that is not a bare key (it has spaces or symbols) is returned unchanged.
    """
    if key in LABELS:
        return LABELS[key]
    if not re.fullmatch(r"[\w+.-]+", key):  # already a phrase ("|Q − Q_O*| over ..."): leave it alone
        return key
    m = _GOAL_KEY.match(key)
    if m:
        base, goal, options = m.groups()
        text = f"{LABELS[base]}, goal {goal}"
        return text + (f", options {options}" if options else "")
    return key.replace("_", " ")


def _humanize(text: str) -> str:
    """Replace raw keys (words with underscores) inside a free text, e.g. a title, by their labels."""
    return re.sub(r"\b[A-Za-z]\w*_[\w+]*", lambda m: label(m.group(0)), text)


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over the last axis: ``y[i] = mean(x[max(0, i-window+1) : i+1])``.

    The first ``window - 1`` points average what there is (no points are lost).
    """
    values = np.asarray(values, dtype=float)
    window = int(window)
    if window < 1:
        raise ValueError(f"window must be at least 1, got {window}")
    if window == 1:
        return values.copy()
    pad = [(0, 0)] * (values.ndim - 1) + [(1, 0)]
    c = np.cumsum(np.pad(values, pad), axis=-1)
    idx = np.arange(1, values.shape[-1] + 1)
    lo = np.maximum(idx - window, 0)
    return (c[..., idx] - c[..., lo]) / (idx - lo)


def auto_window(points: int) -> int:
    """The default smoothing window: ``points // 20`` capped at 20 (1, i.e. none, below 40 points)."""
    return max(1, min(20, points // 20))


def _as_seeds_by_points(name: str, array: np.ndarray) -> np.ndarray:
    array = np.asarray(array, dtype=float)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] == 0:
        raise ValueError(f"curve {name!r} must be a seeds × points array, got shape {array.shape}")
    return array


def draw_curves(ax, curves: dict[str, np.ndarray], xlabel: str = "episode", ylabel: str = "value",
                title: str | None = None, logy: bool = False, x: np.ndarray | None = None,
                smooth: int | str | None = "auto", fraction: bool | None = None,
                references: dict[str, np.ndarray] | None = None, band_alpha: float = 0.25) -> dict:
    """Draw curves (seeds × points each) on ``ax``: the smoothed mean over seeds with a 95% bootstrap band.

    ``smooth``: the moving-average window (:func:`moving_average`, over the points of each seed,
    before the interval over seeds); ``"auto"`` is :func:`auto_window`, ``None`` or 1 none.  When
    smoothing, the raw mean over seeds is drawn faint behind and the window is stated in the y label.
    ``fraction`` (default: whether ``ylabel`` is a key in :data:`FRACTIONS`): means, raw means and
    bands are clipped to [0, 1] and the y axis fixed to [0, 1]; otherwise a curve with no negative
    values has its band clipped at 0.  On a log axis the frame spans the means (÷2, ×3).  ``references`` are drawn dashed as
    their mean over seeds (no band, no smoothing), e.g. an optimal floor.  Raw metric keys in
    ``xlabel``/``ylabel``/``title`` are replaced by :func:`label`.  Returns the artists:
    ``{"lines": {name: Line2D}, "raw": {...}, "bands": {name: PolyCollection}, "window": int}``.
    """
    if not curves:
        raise ValueError("plot_curves needs at least one curve")
    if fraction is None:
        fraction = ylabel in FRACTIONS
    arrays = {name: _as_seeds_by_points(name, a) for name, a in curves.items()}
    points = max(a.shape[1] for a in arrays.values())
    window = auto_window(points) if smooth == "auto" else int(smooth or 1)
    lines, raws, bands = {}, {}, {}
    plotted_means = []
    for name, array in arrays.items():
        xs = np.arange(1, array.shape[1] + 1) if x is None else np.asarray(x, dtype=float)
        if xs.shape != (array.shape[1],):
            raise ValueError(f"curve {name!r} has {array.shape[1]} points but x has {xs.size}")
        raw_mean = array.mean(axis=0)
        smoothed = moving_average(array, window)
        n = smoothed.shape[0]
        mean = smoothed.mean(axis=0)
        if fraction:
            raw_mean, mean = np.clip(raw_mean, 0, 1), np.clip(mean, 0, 1)
        (line,) = ax.plot(xs, mean, label=f"{name} (n={n} seed{'s' if n != 1 else ''})", linewidth=1.8, zorder=3,
                          marker="o" if xs.size <= 30 else None, markersize=4,
                          clip_on=not fraction)  # a fraction of 1 sits on the frame: keep it visible
        lines[name] = line
        plotted_means.append(mean)
        if window > 1:
            (raws[name],) = ax.plot(xs, raw_mean, color=line.get_color(), alpha=0.25, linewidth=0.7, zorder=1)
        if n >= 2:
            _, low, high = curve_band(smoothed, stats_mean, reps=BAND_REPS)
            if fraction:
                low, high = np.clip(low, 0, 1), np.clip(high, 0, 1)
            elif np.all(array >= 0):  # counts and errors: a band below 0 is no information
                low = np.maximum(low, 0.0)
            if logy:  # a lower edge at or below 0 runs off the bottom of the frame (not a hole in the band)
                low = np.where(low > 0, low, 1e-12 * np.nanmax(np.abs(high)))
            bands[name] = ax.fill_between(xs, low, high, color=line.get_color(), alpha=band_alpha, linewidth=0,
                                          zorder=2)
    for name, ref in (references or {}).items():
        ref = _as_seeds_by_points(name, ref).mean(axis=0)
        xs = np.arange(1, ref.size + 1) if x is None else np.asarray(x, dtype=float)
        (lines[name],) = ax.plot(xs, ref, color="0.2", linestyle="--", linewidth=1.2, label=name, zorder=4)
        plotted_means.append(ref)
    if logy:
        ax.set_yscale("log")
        # the lower band edge of a noisy positive curve can dive towards 0: frame the means
        means = np.concatenate(plotted_means)
        means = means[means > 0]
        if means.size:
            ax.set_ylim(means.min() / 2, means.max() * 3)  # a wide band runs off the frame
        from matplotlib.ticker import FuncFormatter, NullFormatter

        plain = FuncFormatter(lambda v, _: f"{v:g}")  # 100, 0.3, not 10^2, 3×10^-1
        ax.yaxis.set_major_formatter(plain)
        low, high = ax.get_ylim()
        ax.yaxis.set_minor_formatter(plain if high / low < 20 else NullFormatter())  # label minors in a short span
    if fraction:
        ax.set_ylim(0, 1)
    ylab = label(ylabel)
    if window > 1:
        ylab += f"\n({window}-point moving average)" if x is not None else f"\n({window}-episode moving average)"
    if x is None:  # points are episodes (or steps) 1..n: integer ticks
        from matplotlib.ticker import MaxNLocator

        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel(label(xlabel))
    ax.set_ylabel(ylab)
    ax.set_title(_humanize(title) if title else f"{label(ylabel)} by {label(xlabel)}", fontsize=10)
    ax.grid(True, alpha=0.3)
    handles = [*lines.values()]
    if raws:
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], color="0.4", alpha=0.4, linewidth=0.7, label="unsmoothed mean over seeds"))
    if bands:
        from matplotlib.patches import Patch

        handles.append(Patch(color="0.4", alpha=band_alpha, linewidth=0, label="95% CI over seeds (bootstrap)"))
    if len(handles) > 5:  # many curves: the legend goes right of the axes, off the data
        ax.legend(handles=handles, fontsize=8, frameon=False, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    else:
        ax.legend(handles=handles, fontsize=8, frameon=True, framealpha=0.85, edgecolor="none")
    return {"lines": lines, "raw": raws, "bands": bands, "window": window}


def curves_figure(curves: dict[str, np.ndarray], **kwargs):
    """A new ``matplotlib.figure.Figure`` with :func:`draw_curves` on its one axes (not pyplot-managed)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.2), dpi=120)
    ax = fig.add_subplot()
    draw_curves(ax, curves, **kwargs)
    if ax.get_legend() is not None and ax.get_legend().get_bbox_to_anchor().x0 > ax.bbox.x1 - 1:  # outside
        fig.set_figwidth(9.0)
    fig.tight_layout()
    return fig


def plot_curves(curves: dict[str, np.ndarray], path: str | os.PathLike, xlabel: str = "episode",
                ylabel: str = "value", title: str | None = None, logy: bool = False,
                x: np.ndarray | None = None, smooth: int | str | None = "auto", fraction: bool | None = None,
                references: dict[str, np.ndarray] | None = None) -> Path:
    """Draw each ``curves[name]`` (seeds × points) as in :func:`draw_curves`; save a PNG.

    ``x`` gives the abscissa (default ``1..points``); curves may have different numbers of
    points only when ``x`` is not given. Returns the path written.
    """
    if not curves:
        raise ValueError("plot_curves needs at least one curve")
    fig = curves_figure(curves, xlabel=xlabel, ylabel=ylabel, title=title, logy=logy, x=x, smooth=smooth,
                        fraction=fraction, references=references)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


def summary_table(finals: dict[str, np.ndarray], metric: str = "final", digits: int = 3) -> str:
    """Markdown table: one row per variant with ``IQM [low, high]`` (the interquartile mean over seeds
    and its 95 % stratified-bootstrap interval, :mod:`skillworks.stats`), the mean, and ``n`` seeds.

    NaN entries (e.g. failed seeds) are left out of that variant's statistics.
    """
    if not finals:
        raise ValueError("summary_table needs at least one variant")
    lines = [f"| variant | {metric}: IQM [95% CI] | mean | n seeds |", "|---|---|---|---|"]
    for name, values in finals.items():
        values = np.asarray(values, dtype=float).ravel()
        values = values[~np.isnan(values)]
        if values.size == 0:
            lines.append(f"| {name} | — | — | 0 |")
            continue
        ci = interval(values, iqm)
        lines.append(f"| {name} | {ci.point:.{digits}g} [{ci.low:.{digits}g}, {ci.high:.{digits}g}] "
                     f"| {float(values.mean()):.{digits}g} | {values.size} |")
    return "\n".join(lines) + "\n"
