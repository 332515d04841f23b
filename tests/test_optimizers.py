"""Black-box optimisers: known optima, the lecture ES against a hand computation, cma parity, seeds."""

import subprocess
import sys

import numpy as np
import pytest

from skills import optimizers as O
from skills.policies import particle_structured
from worlds.particle import SOLVED_RETURN, batch_rollout


def sphere(x):
    return float(np.sum((np.asarray(x) - 1.0) ** 2))


def sphere_batch(X):
    return np.sum((np.asarray(X) - 1.0) ** 2, axis=1)


def rosenbrock(x):
    x = np.asarray(x)
    return float(np.sum(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2))


def particle_returns(X):
    pol = particle_structured()
    return batch_rollout(lambda s: pol.batch_act(X, s), n=len(X), invalid="nan")


@pytest.mark.parametrize("form", ["slide", "sigma"])
def test_lecture_es_update_by_hand(form):
    es = O.LectureES([0.5, -1.0], sigma=[1.0, 2.0], popsize=4, n_elite=2, form=form, seed=7)
    X = es.ask()
    y = np.random.default_rng(7).standard_normal((4, 2))
    spread = np.array([1.0, 4.0]) if form == "slide" else np.array([1.0, 2.0])  # σ² vs σ
    assert np.allclose(X, np.array([0.5, -1.0]) + spread * y, rtol=0, atol=1e-15)
    f = np.array([3.0, 1.0, 4.0, 2.0])          # elites: rows 1 and 3
    es.tell(X, f)
    e = X[[1, 3]]
    assert np.allclose(es.mean, (e[0] + e[1]) / 2)
    assert np.allclose(es.var, ((e[0] - [0.5, -1.0]) ** 2 + (e[1] - [0.5, -1.0]) ** 2) / 2)
    assert es.best_f == 1.0 and np.array_equal(es.best_x, X[1])


def test_lecture_es_as_written_never_solves_the_particle_but_the_corrected_form_does():
    slide = O.maximize(None, O.LectureES(np.zeros(6), 1.0, 20, 5, "slide", seed=1), max_iter=30,
                       batch=particle_returns, target=SOLVED_RETURN, progress=False)
    assert slide.solved_at is None and slide.value < SOLVED_RETURN
    corrected = O.maximize(None, O.LectureES(np.zeros(6), 1.0, 20, 5, "sigma", seed=1), max_iter=30,
                           batch=particle_returns, target=SOLVED_RETURN, progress=False)
    assert corrected.solved_at is not None and corrected.solved_at <= 600


@pytest.mark.parametrize("make", [
    lambda: O.LectureES(np.zeros(4), 1.0, 20, 5, "sigma", seed=0),
    lambda: O.CEM(np.zeros(4), 1.0, 20, 5, seed=0),
    lambda: O.OnePlusOneES(np.zeros(4), 1.0, seed=0),
    lambda: O.CMAES(np.zeros(4), 1.0, seed=1),
    lambda: O.CMAES(np.zeros(4), 1.0, seed=1, surrogate=True),
    lambda: O.FiniteDifference(np.zeros(4), step_size=0.4, delta=1e-5, seed=0),
], ids=["lecture-sigma", "cem", "one-plus-one", "cma", "lq-cma", "finite-difference"])
def test_sphere_optimum(make):
    r = O.minimize(sphere, make(), max_evals=3000, target=1e-8, progress=False)
    assert r.value <= 1e-8 and np.allclose(r.x, 1.0, atol=1e-3)


@pytest.mark.parametrize("make", [
    lambda: O.CMAES(np.zeros(3), 0.5, seed=1),
    lambda: O.OnePlusOneES(np.zeros(2), 0.5, seed=0),
], ids=["cma-3d", "one-plus-one-2d"])
def test_rosenbrock_optimum(make):
    r = O.minimize(rosenbrock, make(), max_evals=20000, target=1e-8, progress=False)
    assert r.value <= 1e-8 and np.allclose(r.x, 1.0, atol=1e-3)


def test_finite_difference_gradient_is_exact_for_a_linear_function():
    rng = np.random.default_rng(0)
    g = np.array([1.0, -2.0, 0.5])
    theta = rng.standard_normal((8, 3))
    assert np.allclose(O.FiniteDifference.estimate(theta, theta @ g, lam=1e-12), g, atol=1e-9)


def test_cmaes_matches_cma_run_directly():
    import cma

    ours = O.minimize(None, O.CMAES(np.zeros(5), 0.7, popsize=8, seed=3), max_iter=5, batch=sphere_batch,
                      progress=False).history.points
    es = cma.CMAEvolutionStrategy(np.zeros(5), 0.7, {"popsize": 8, "seed": 3, "verbose": -9})  # seeds np.random
    direct = []
    for _ in range(5):
        Y = es.ask()
        es.tell(Y, list(sphere_batch(np.asarray(Y))))
        direct.extend(Y)
    assert np.array_equal(np.asarray(ours), np.asarray(direct))


def test_batch_pool_and_serial_evaluation_agree():
    runs = [O.minimize(sphere if b is None else None, O.CEM(np.zeros(3), 1.0, 10, seed=4), max_iter=5,
                       batch=b, workers=w, progress=False).history.values
            for b, w in ((None, 0), (sphere_batch, 0), (None, 2))]
    assert runs[0] == runs[1] == runs[2]


def test_maximize_reports_values_in_the_callers_sign():
    r = O.maximize(lambda x: -sphere(x), O.CEM(np.zeros(2), 1.0, 10, seed=0), max_iter=20, progress=False)
    assert r.value == max(r.history.values) and r.value > -1e-2
    assert r.history.evals_to_reach(r.value, maximize=True) <= r.n_evals


SCRIPT = """
import numpy as np
from skills import optimizers as O
r = O.minimize(lambda x: float(np.sum((x - 1) ** 2)), O.{name}, max_evals=60, progress=False)
print(repr(r.history.values[-1]), repr(float(r.value)))
"""


@pytest.mark.parametrize("name", ["CEM(np.zeros(3), 1.0, 10, seed=5)", "OnePlusOneES(np.zeros(3), 1.0, seed=5)",
                                  "CMAES(np.zeros(3), 1.0, seed=5)", "FiniteDifference(np.zeros(3), seed=5)"])
def test_same_seed_same_results_in_a_new_process(name):
    out = [subprocess.run([sys.executable, "-c", SCRIPT.format(name=name)], capture_output=True, text=True,
                          check=True, env={"PYTHONHASHSEED": str(h), "PATH": ""}, cwd=".").stdout for h in (1, 2)]
    assert out[0] == out[1] and out[0]


def test_bad_arguments():
    with pytest.raises(ValueError, match="n_elite"):
        O.LectureES(np.zeros(2), popsize=4, n_elite=5)
    with pytest.raises(ValueError, match="form"):
        O.LectureES(np.zeros(2), form="sigma2")
    with pytest.raises(ValueError, match="sigma"):
        O.CEM(np.zeros(2), sigma=-1.0)
    with pytest.raises(ValueError, match="never ends"):
        O.minimize(sphere, O.CEM(np.zeros(2)))
    with pytest.raises(ValueError, match="not a SurrogatePopulation setting"):
        O.CMAES(np.zeros(2), surrogate=True, surrogate_settings={"tau": 0.5})
    with pytest.raises(ValueError, match="values for a population"):
        opt = O.CEM(np.zeros(2), popsize=4)
        opt.tell(opt.ask(), [1.0, 2.0])
