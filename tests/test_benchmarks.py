"""Every benchmark script compiles, says what it measures, and prints its figures through ``emit``."""

import ast
import importlib
import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks._report import emit

SCRIPTS = sorted((Path(__file__).resolve().parents[1] / "benchmarks").glob("bench_*.py"))


def test_there_are_benchmarks():
    assert {p.stem for p in SCRIPTS} >= {"bench_gridworld", "bench_worlds", "bench_dmp", "bench_es",
                                         "bench_option_critic", "bench_hierarchy", "bench_ablations"}


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: p.stem)
def test_script_compiles_with_a_docstring_and_a_main(path):
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    assert ast.get_docstring(tree), f"{path.name} has no module docstring"
    names = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    assert "main" in names, f"{path.name} has no main()"


def test_emit_prints_one_json_object_per_line(capsys):
    line = emit("x_per_s", 2.5, "steps/s", "peer", 1.25, 2.0, budget_steps=10)
    printed = capsys.readouterr().out.strip().splitlines()
    assert len(printed) == 1 and json.loads(printed[0]) == line
    assert list(line)[:6] == ["figure", "value", "unit", "peer", "peer_value", "ratio"]
    assert line["budget_steps"] == 10


def test_seed_summary_is_the_iqm_with_a_stratified_bootstrap_interval_recomputed_by_hand():
    from benchmarks._report import BOOTSTRAP_REPS, seed_summary

    line = seed_summary([3, 5, None, 7, 2, 9, 4, 6], cap=11)        # sorted 2 3 4 5 6 7 9 11: mean(4, 5, 6, 7)
    assert (line["iqm"], line["n"]) == (5.5, 8)
    x = np.array([3.0, 5, 11, 7, 2, 9, 4, 6])
    boot = np.sort(x[np.random.default_rng(0).integers(0, 8, size=(BOOTSTRAP_REPS, 8))], axis=1)[:, 2:6].mean(axis=1)
    assert [line["iqm_low"], line["iqm_high"]] == pytest.approx(np.quantile(boot, [0.025, 0.975]), abs=1e-4)
    grid = np.array([[1.0, 10.0], [2, 20], [3, 30], [4, 40]])           # 4 seeds × 2 tasks: mean(3, 4, 10, 20)
    line = seed_summary(grid)
    idx = np.random.default_rng(0).integers(0, 4, size=(BOOTSTRAP_REPS, 4, 2))
    boot = np.sort(grid[idx, [0, 1]].reshape(BOOTSTRAP_REPS, 8), axis=1)[:, 2:6].mean(axis=1)
    assert line["iqm"] == 9.25 and line["n"] == 8
    assert [line["iqm_low"], line["iqm_high"]] == pytest.approx(np.quantile(boot, [0.025, 0.975]), abs=1e-4)


def test_seed_summary_improvement_ranks_a_censored_run_below_every_finished_one():
    from benchmarks._report import BOOTSTRAP_REPS, seed_summary

    line = seed_summary([1, 2, None], [3, float("inf")], higher_is_better=False, cap=10, peer_cap=100)
    # wins 1<3, 1<∞, 2<3, 2<∞, a tie ∞=∞, a loss ∞>3 (at the caps 10 < 100 would have been a win)
    assert line["probability_of_improvement"] == pytest.approx(4.5 / 6, abs=1e-4)
    assert (line["peer_iqm"], line["peer_n"], line["iqm"]) == (51.5, 2, pytest.approx(13 / 3, abs=1e-4))
    rng = np.random.default_rng(0)
    a, b = np.array([1.0, 2, np.inf])[rng.integers(0, 3, (BOOTSTRAP_REPS, 3))], np.array([3.0, np.inf])[
        rng.integers(0, 2, (BOOTSTRAP_REPS, 2))]
    boot = ((a[:, :, None] < b[:, None]) + 0.5 * (a[:, :, None] == b[:, None])).mean(axis=(1, 2))
    assert [line["probability_of_improvement_low"], line["probability_of_improvement_high"]] == pytest.approx(
        np.quantile(boot, [0.025, 0.975]), abs=1e-4)
    assert seed_summary([5.0, 6.0], [1.0, 2.0])["probability_of_improvement"] == 1.0


def test_seed_summary_refuses_bad_values():
    from benchmarks._report import seed_summary

    with pytest.raises(ValueError, match="censored run .* no cap"):
        seed_summary([1.0, None])
    with pytest.raises(ValueError, match="nan"):
        seed_summary([1.0, float("nan")])
    with pytest.raises(ValueError, match="peer_values must cover the same 2 tasks"):
        seed_summary([[1.0, 2.0]], [1.0])
    with pytest.raises(TypeError, match="values must hold numbers"):
        seed_summary(["a", 1.0])


def _fake_benchmarks(monkeypatch) -> dict:
    """Each benchmark's runs replaced by fixed per-seed values (∞/None: censored); how to call it, and per
    figure the values at their caps (ours, peer)."""
    from types import SimpleNamespace as NS

    mods = {m: importlib.import_module(f"benchmarks.{m}")
            for m in ("bench_es", "bench_microdata", "_microdata_bo", "_microdata_hallway", "_microdata_mountaincar",
                      "_microdata_pendulum", "_course_natural", "_course_reps", "_course_seds")}
    inf = float("inf")
    es = dict(zip(range(1, 11), [40.0, 60, inf, 50, 70, 45, 65, 55, 75, 35]))
    cma = dict(zip(range(1, 11), [100.0, 80, 120, inf, 90, 95, 85, 110, 105, 99]))
    few = dict(zip(range(1, 11), [2, 3, None, 2, 2, 4, 3, 2, 5, 3]))
    at = lambda table, seeds, cap: [cap if table[s] in (None, inf) else table[s] for s in seeds]  # noqa: E731
    for m in ("bench_es", "_course_reps", "bench_microdata"):
        monkeypatch.setattr(mods[m], "pycma_direct", lambda x0, returns, s, budget=2000: cma[s])
    monkeypatch.setattr(mods["bench_es"], "episodes", lambda make, returns, s, budget=2000: es[s])
    monkeypatch.setattr(mods["_course_reps"], "episodes", lambda make, returns, s, budget=2000: es[s])
    monkeypatch.setattr(mods["bench_microdata"], "es_episodes", lambda make, returns, s, budget=2000: es[s])
    monkeypatch.setattr(mods["bench_microdata"], "model_based", lambda c, s: (few[s] or inf, [-50.0]))
    for m in ("_microdata_bo", "_microdata_hallway", "_microdata_mountaincar", "_microdata_pendulum"):
        monkeypatch.setattr(mods["bench_microdata"], m, NS(figures=lambda: None))
    monkeypatch.setattr(mods["_microdata_bo"], "BayesOpt", lambda bounds, seed: seed)
    monkeypatch.setattr(mods["_microdata_bo"], "O", NS(maximize=lambda f, s, **kw: NS(solved_at=few[s], value=-50.0)))
    monkeypatch.setattr(mods["_microdata_bo"], "episodes", lambda make, returns, s, budget: es[s])
    grid = lambda f: [[f(s, i) for i in range(8)] for s in range(10)]  # noqa: E731
    ours_h = lambda s, i: None if s == i == 0 else 1 + (s + i) % 3  # noqa: E731
    dmp_h = lambda s, i: None if (s * i) % 7 == 3 else 80 * ((s * i) % 4)  # noqa: E731
    monkeypatch.setattr(mods["_microdata_hallway"], "model_based_episodes",
                        lambda i, c: {"episodes": ours_h(c.seed, i) if c.explore_steps > 8 else 2})
    monkeypatch.setattr(mods["_microdata_hallway"], "peer_episodes", lambda k, i, c: {"episodes": dmp_h(c.seed, i)})
    monkeypatch.setattr(mods["_microdata_mountaincar"], "mountaincar_model_based",
                        lambda s, c: {"episodes": few[s], "returns": [91.0]})
    monkeypatch.setattr(mods["_microdata_mountaincar"], "mountaincar", lambda seed, popsize, max_iter: {
        "solved_at": None if cma[seed] == inf else int(cma[seed])})
    monkeypatch.setattr(mods["_microdata_pendulum"], "pendulum_swingup", lambda s, c: {
        "episodes": few[s] or 12, "held": few[s] is not None})
    monkeypatch.setattr(mods["_microdata_pendulum"], "qlearning_episodes", lambda s, b: {
        "episodes": None if cma[s] == inf else 1000})
    monkeypatch.setattr(mods["_microdata_pendulum"], "gps_success", lambda **kw: {
        "gps": 0.9, "mpc": 1.0, "trajectories_held": 1.0, "losses": [0.1]})
    nac = {"episodes": [es[s] for s in range(1, 6)], "median": float(np.median([es[s] for s in range(1, 6)]))}
    ref = {"episodes": [cma[s] for s in range(1, 6)], "median": float(np.median([cma[s] for s in range(1, 6)]))}
    monkeypatch.setattr(mods["_course_natural"], "pendulum_nac_vs_reinforce", lambda *a, **kw: {
        "episodic NAC": nac, "REINFORCE with baseline": ref, "REINFORCE without baseline": ref, "ratio": 1.5})
    fractions = {f"{k}_{w}_{key}": (v if key == "per_seed" else float(np.mean(v)))
                 for k, v in (("seds", [0.9, 1.0, 0.8, 0.95, 0.85]), ("dmp", [0.5, 0.7, 0.6, 0.9, 0.4]))
                 for w in ("heldout", "far", "door") for key in ("per_seed", "success")}
    monkeypatch.setattr(mods["_course_seds"], "run", lambda config: {
        **fractions, "heldout_starts": 100, "far_starts": 100, "door_starts": 10, "seds_fit_error_mean": 0.1})
    seeds5, seeds10 = range(1, 6), range(1, 11)
    seds = ([0.9, 1.0, 0.8, 0.95, 0.85], [0.5, 0.7, 0.6, 0.9, 0.4])
    return {
        mods["bench_es"].main: {f: (at(es, seeds5, 2001), at(cma, seeds5, 2001)) for f in (
            "particle_structured_episodes", "particle_unstructured_episodes", "cma_episodes")},
        mods["bench_microdata"].main: {f: (at(few, seeds10, 11), at(es, seeds10, 2001)) for f in (
            "particle_model_based_episodes", "particle_model_based_policy_episodes")},
        mods["_microdata_bo"].figures: {"particle_bo_episodes": (at(few, seeds10, 101), at(es, seeds10, 2001))},
        mods["_microdata_hallway"].figures: {"model_based_hallway_skill_episodes": (
            grid(lambda s, i: ours_h(s, i) or 11), grid(lambda s, i: 641 if dmp_h(s, i) is None else dmp_h(s, i)))},
        mods["_microdata_mountaincar"].figures: {"mountaincar_model_based_episodes": (
            at(few, seeds10, 11), at(cma, seeds10, 1001))},
        mods["_microdata_pendulum"].figures: {"pendulum_swingup_model_based_episodes": (
            at(few, seeds10, 13), [1000 if cma[s] < inf else 4001 for s in seeds10])},
        mods["_course_natural"].figures: {"pendulum_nac_vs_reinforce": (at(es, seeds5, 1001), at(cma, seeds5, 1001))},
        mods["_course_reps"].figures: {"particle_reps_episodes": (at(es, seeds5, 2001), at(cma, seeds5, 2001))},
        mods["_course_seds"].figures: {f: seds for f in ("seds_far_start_success", "seds_heldout_success",
                                                         "seds_door_start_success",
                                                         "seds_far_start_success_small_margin")},
    }


def _check_keys(line: dict, ours, peer=None) -> None:
    """``line`` holds the IQM of ``ours`` (and ``peer``) with the bootstrap interval and the improvement keys."""
    from skillworks import stats

    for prefix, x in (("", ours), ("peer_", peer)) if peer is not None else (("", ours),):
        ci = stats.interval(np.asarray(x, dtype=float), stats.iqm, reps=2000, seed=0)
        assert [line[f"{prefix}iqm{k}"] for k in ("", "_low", "_high")] == pytest.approx(
            [ci.point, ci.low, ci.high], abs=1e-4), line["figure"]
        assert line[f"{prefix}n"] == np.size(x)
    if peer is not None:
        p = [line[f"probability_of_improvement{k}"] for k in ("_low", "", "_high")]
        assert 0.0 <= p[0] <= p[1] <= p[2] <= 1.0, line["figure"]
    else:
        assert "probability_of_improvement" not in line


def _lines(capsys) -> dict:
    return {d["figure"]: d for d in (json.loads(t) for t in capsys.readouterr().out.splitlines() if t.startswith("{"))}


def test_every_seed_aggregate_figure_carries_the_iqm_of_its_values_at_their_caps(monkeypatch, capsys):
    for run, expected in _fake_benchmarks(monkeypatch).items():
        run()
        lines = _lines(capsys)
        for figure, (ours, peer) in expected.items():
            _check_keys(lines[figure], ours, peer)
        if "cma_episodes" in lines:                         # the headline stays the median, ∞ counted as ∞
            assert lines["particle_structured_episodes"]["value"] == 60.0
            assert lines["particle_structured_episodes"]["probability_of_improvement"] == pytest.approx(20.5 / 25)


def test_the_course_learners_print_their_iqm_keys_at_a_tiny_size(monkeypatch, capsys):
    from benchmarks import _course_cartpole, _course_ddpg

    _course_cartpole.figures(seeds=(10, 11), budget=3, workers=1)
    _course_ddpg.figures(budget=20, seeds=(1, 2), workers=1)
    lines = _lines(capsys)
    criterion = lines["cartpole_reinforce_criterion_episode"]
    _check_keys(criterion, criterion["per_seed"])
    for figure in ("cartpole_reinforce_greedy_mean", "cartpole_reinforce_first_500_episode"):
        _check_keys(lines[figure], lines[figure]["per_seed"], lines[figure]["peer_per_seed"])
    for figure in ("pendulum_ddpg_return", "project_pendulum_ddpg_return"):
        line = lines[figure]                                # two seeds: IQM = mean = median
        assert line["n"] == line["peer_n"] == 2 and line["iqm"] == pytest.approx(line["value"], abs=1e-3)
        assert line["iqm_low"] <= line["iqm"] <= line["iqm_high"] and 0 <= line["probability_of_improvement"] <= 1
