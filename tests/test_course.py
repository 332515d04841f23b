"""Course reproductions that fit the test budget (the rest: skillworks course, results in the README)."""

import numpy as np
import pytest

from skillworks.experiments import course


@pytest.mark.slow
def test_particle_structured_policy_learns_far_sooner_than_unstructured():
    res = course.particle()
    structured, unstructured = res["lecture ES / structured"], res["lecture ES / unstructured"]
    assert np.median(structured) <= 400 and all(np.isfinite(structured[:4]))
    assert not any(np.isfinite(unstructured))          # not within the lecture's 30 iterations
    assert np.median(res["lq-CMA-ES / structured"]) <= 150
    assert np.median(res["lq-CMA-ES / structured"]) < np.median(res["lq-CMA-ES / unstructured"])


@pytest.mark.slow
def test_mountain_car_linear_policy_solved():
    res = course.mountaincar(seed=0)
    assert res["solved_at"] is not None and res["best_return"] > 90


@pytest.mark.slow
def test_cartpole_reinforce_reaches_the_cap_where_the_lean_policy_averages_about_42():
    res = course.cartpole(episodes=600, seed=0)
    assert 35 <= res["lean_mean_steps"] <= 50
    assert res["reinforce_first_500_at"] is not None
