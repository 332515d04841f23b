"""Plots: titles, labelled axes, legends, smoothing, fraction clipping, raw-key labels, colour bar."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from matplotlib.collections import PolyCollection

from skillworks.plots import (BAND_REPS, FRACTIONS, LABELS, auto_window, curves_figure, draw_curves, label,
                              mean_ci, moving_average, plot_curves)
from skillworks.stats import curve_band
from skillworks.stats import mean as stats_mean


def _assert_labelled(fig, legend=True):
    ax = fig.axes[0]
    assert ax.get_title().strip(), "no title"
    assert ax.get_xlabel().strip() and ax.get_ylabel().strip(), "unlabelled axis"
    if legend:
        assert ax.get_legend() is not None and ax.get_legend().get_texts(), "no legend"
    return ax


def _band_y(band: PolyCollection) -> np.ndarray:
    return np.concatenate([p.vertices[:, 1] for p in band.get_paths()])


# --------------------------------------------------------------------------- smoothing
def test_moving_average_is_the_trailing_mean_in_closed_form():
    x = np.arange(1.0, 11.0)  # 1..10
    w = 3
    y = moving_average(x, w)
    # y_i = mean(x_{max(0,i-w+1)}..x_i): the first w-1 average what there is, then (x_{i-1}+x_i+x_{i+1})/3 = i
    np.testing.assert_allclose(y, [1.0, 1.5] + [float(i) for i in range(2, 10)])
    rng = np.random.default_rng(0)
    z = rng.normal(size=(4, 37))
    expect = np.array([[z[s, max(0, i - 6):i + 1].mean() for i in range(37)] for s in range(4)])
    np.testing.assert_allclose(moving_average(z, 7), expect)
    np.testing.assert_array_equal(moving_average(z, 1), z)
    with pytest.raises(ValueError):
        moving_average(z, 0)


def test_curves_are_smoothed_with_the_window_stated_and_the_raw_mean_faint_behind():
    rng = np.random.default_rng(1)
    data = rng.random((5, 400)) * 100 + 10
    fig = curves_figure({"a": data}, xlabel="episode", ylabel="steps per episode", smooth=20)
    ax = _assert_labelled(fig)
    assert "20-episode moving average" in ax.get_ylabel()
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    main = next(ln for k, ln in lines.items() if k.startswith("a (n=5"))
    np.testing.assert_allclose(main.get_ydata(), moving_average(data, 20).mean(axis=0))
    faint = [ln for ln in ax.get_lines() if ln is not main and ln.get_alpha() is not None and ln.get_alpha() < 0.5]
    assert len(faint) == 1
    np.testing.assert_allclose(faint[0].get_ydata(), data.mean(axis=0))
    band = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert len(band) == 1 and 0.2 <= band[0].get_alpha() <= 0.35  # visible
    _, low, high = curve_band(moving_average(data, 20), stats_mean, reps=BAND_REPS)
    y = _band_y(band[0])
    assert np.isclose(y.max(), high.max()) and np.isclose(y.min(), low.min())
    assert band_legend(ax) == "95% CI over seeds (bootstrap)"


def band_legend(ax) -> str:
    return next(t.get_text() for t in ax.get_legend().get_texts() if "CI" in t.get_text())


def test_auto_window_and_no_smoothing():
    assert auto_window(1000) == 20 and auto_window(200) == 10 and auto_window(30) == 1
    fig = curves_figure({"a": np.arange(12.0)[None]}, smooth="auto")
    ax = _assert_labelled(fig)
    assert "moving average" not in ax.get_ylabel()
    assert len(ax.get_lines()) == 1  # no faint copy when nothing is smoothed


# --------------------------------------------------------------------------- fractions
@pytest.mark.parametrize("how", ["flag", "key"])
def test_fractions_are_clipped_to_the_unit_interval(how):
    rng = np.random.default_rng(2)
    data = np.clip(rng.normal(0.95, 0.1, size=(3, 8)), 0, 1)  # a t band of 3 seeds would leave [0, 1]
    data[:, 0] = [0.0, 0.0, 0.1]
    kwargs = {"fraction": True, "ylabel": "fraction cleared"} if how == "flag" else {"ylabel": "cleared"}
    fig = curves_figure({"a": data}, x=np.arange(0, 40, 5), smooth=None, **kwargs)
    ax = _assert_labelled(fig)
    assert ax.get_ylim() == (0.0, 1.0)
    mean, half, _ = mean_ci(data)
    assert (mean + half).max() > 1 and (mean - half).min() < 0  # unclipped it would leave [0, 1]
    bands = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert bands
    for band in bands:
        y = _band_y(band)
        assert y.min() >= 0.0 and y.max() <= 1.0
    for line in ax.get_lines():
        y = np.asarray(line.get_ydata(), dtype=float)
        assert np.nanmin(y) >= 0 and np.nanmax(y) <= 1
    if how == "key":
        assert ax.get_ylabel() == LABELS["cleared"]


# --------------------------------------------------------------------------- labels
def test_raw_keys_get_human_labels():
    assert label("steps_G1") == LABELS["steps_G1"] == "steps per episode, goal G1"
    assert label("steps_G2_A+H") == "steps per episode, goal G2, options A+H"
    assert label("some_new_metric") == "some new metric"
    assert label("|Q − Q_O*| over pairs") == "|Q − Q_O*| over pairs"  # a phrase, not a key: unchanged
    assert "cleared" in FRACTIONS
    fig = curves_figure({"A": np.ones((2, 50)), "H": np.full((2, 50), 2.0)}, ylabel="steps_G1",
                        title="hallway-options: steps_G1 (mean, 95% CI)")
    ax = _assert_labelled(fig)
    assert "steps_G1" not in ax.get_ylabel() and ax.get_ylabel().startswith("steps per episode, goal G1")
    assert "steps_G1" not in ax.get_title() and "goal G1" in ax.get_title()


def test_every_curve_figure_has_a_title_even_when_none_is_given(tmp_path):
    fig = curves_figure({"a": np.ones((1, 5))}, xlabel="episode", ylabel="rms_error")
    ax = _assert_labelled(fig)
    assert ax.get_title() == "RMS error of the value estimate by episode"


def test_references_are_dashed_and_unsmoothed_and_draw_curves_returns_artists():
    from matplotlib.figure import Figure

    ax = Figure().add_subplot()
    floor = np.array([[5.0] * 50 + [9.0] * 50])
    art = draw_curves(ax, {"a": np.random.default_rng(3).random((2, 100)) + 10}, smooth=10, logy=True,
                      references={"floor": floor})
    assert art["window"] == 10 and set(art["lines"]) == {"a", "floor"} and set(art["bands"]) == {"a"}
    ref = art["lines"]["floor"]
    assert ref.get_linestyle() == "--"
    np.testing.assert_array_equal(ref.get_ydata(), floor[0])
    assert ax.get_yscale() == "log" and ax.get_legend() is not None


def test_plot_curves_saves_png(tmp_path):
    path = plot_curves({"a": np.random.default_rng(4).random((3, 60))}, tmp_path / "x" / "c.png", ylabel="steps_G2")
    assert path == tmp_path / "x" / "c.png" and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------- value iteration
def test_value_iteration_figure_has_a_colour_bar_and_titles():
    from skillworks.tasks.hallway.experiment import HallwayConfig, planning_figure

    fig = planning_figure(HallwayConfig(seeds=1, episodes=2, workers=1))
    assert fig._suptitle is not None and "value iteration" in fig._suptitle.get_text().lower()
    panels = [ax for ax in fig.axes if ax.images]
    assert len(panels) == 6 and all(ax.get_title() for ax in panels)
    bars = [ax for ax in fig.axes if not ax.images]
    assert len(bars) == 1, "one colour bar axes"
    cbar_ax = bars[0]
    assert cbar_ax.get_ylabel().strip()  # the colour bar's label (values)
    assert any(getattr(c, "colorbar", None) is not None for c in cbar_ax.collections) or \
        getattr(cbar_ax, "_colorbar", None) is not None
    low, high = cbar_ax.get_ylim()
    assert low == 0.0 and high > 0.0


def test_bands_of_non_negative_curves_stay_at_or_above_zero():
    data = np.array([[0.0, 10.0, 200.0, 5.0], [1.0, 400.0, 3.0, 6.0]])  # steps: a t band of 2 seeds dives below 0
    fig = curves_figure({"a": data}, x=np.arange(4), smooth=None, ylabel="primitive steps per evaluation episode")
    ax = _assert_labelled(fig)
    (band,) = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert _band_y(band).min() >= 0.0
