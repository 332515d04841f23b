"""The one save/load base, ``options.core.saveable.Checkpointable``, checked for every class that derives from it.

Every class of ``options``, ``skills`` and ``skillworks`` that saves derives from the base; each
writes exactly one file into an empty folder and loads back to equal state (config and arrays).
A class added without a case here fails the first test.  Old checkpoints: the option policy
gradient's two-file layout (version 2) still loads, or names the file that is missing; a
version the class does not read says which version wrote it and which this is; the shipped
trained skills load as they are.
"""

from __future__ import annotations

import importlib
import json
import inspect
import pkgutil
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import options
import skills
import skillworks
from options.core import checkpoint
from options.core.checkpoint import CheckpointError
from options.core.saveable import Checkpointable

from test_protocol import CASES as LEARNER_CASES  # noqa: E402  (the learners' conformance cases, with their code)

PACKAGES = (options, skills, skillworks)


def _import_all() -> None:
    for pkg in PACKAGES:
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            if not info.name.endswith("__main__"):
                importlib.import_module(info.name)


def _subclasses(cls: type) -> set[type]:
    out = set()
    for sub in cls.__subclasses__():
        out |= {sub} | _subclasses(sub)
    return out


def _name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


BASES = {"skills.base.Skill", "skills.policies.TorchPolicy", "skillworks.tasks.kitchen.skills.KitchenSkill"}
"""Bases that are not abstract but are never saved as themselves (no behaviour of their own)."""


def saving_classes() -> dict[str, type]:
    """Every concrete class of ours on the base, by qualified name (after importing every module)."""
    _import_all()
    return {_name(c): c for c in _subclasses(Checkpointable)
            if c.__module__.split(".")[0] in ("options", "skills", "skillworks") and not inspect.isabstract(c)
            and not c.__name__.startswith("_") and _name(c) not in BASES}


def _kitchen(cls_name: str) -> Callable[[], Any]:
    def make():
        from skillworks.tasks.kitchen import skills as ks
        from worlds.kitchen import KITCHEN
        skill = getattr(ks, cls_name)(0, 2, cls_name not in ("PushApproach", "Push"), str(KITCHEN))
        if skill.n_params:
            skill.set_params(skill.get_params() * 1.25)
        return skill
    return make


def _perturbed(skill):
    theta = skill.get_params()
    skill.set_params(theta + np.random.default_rng(0).normal(scale=0.1, size=theta.shape))
    return skill


def _estimator(name: str):
    from options.core import values as V
    from options.core.transition import Transition

    est = {"MonteCarlo": lambda: V.MonteCarlo(V.Tabular(5)), "TD0": lambda: V.TD0(V.Tabular(5), alpha=0.1),
           "NStepTD": lambda: V.NStepTD(V.Tabular(5), n=2, alpha=0.1),
           "TDLambda": lambda: V.TDLambda(V.Tabular(5), lam=0.5, alpha=0.1)}[name]()
    for s in range(4):
        est.update(Transition.step(s, 0, 1.0 + s, s + 1, gamma=0.9, terminated=s == 3))
    return est


def _other_cases() -> dict[str, tuple[Callable[[], Any], Callable[[], dict]]]:
    from options.regions import LogisticRegion
    from skills import dmp, gps, policies, seds

    cases: dict[str, tuple[Callable[[], Any], Callable[[], dict]]] = {
        f"options.core.values.{n}": (lambda n=n: _estimator(n), dict) for n in ("MonteCarlo", "TD0", "NStepTD", "TDLambda")}
    cases |= {
        "options.regions.LogisticRegion": (lambda: LogisticRegion("r", np.array([1.5, -2.0]), 0.3, threshold=0.6), dict),
        "skills.dmp.DMP": (lambda: _perturbed(dmp.DMP(n_dims=2, n_basis=10)), dict),
        "skills.seds.SEDS": (lambda: seds.SEDS(n_dims=2, n_components=2), dict),
        "skills.policies.LinearPolicy": (lambda: _perturbed(policies.LinearPolicy(3, 2)), dict),
        "skills.policies.StableLinearPolicy": (lambda: _perturbed(policies.StableLinearPolicy(2)), dict),
        "skills.policies.MLPPolicy": (lambda: policies.MLPPolicy(3, 2, hidden=(8,), seed=0), dict),
        "skills.policies.SoftmaxPolicy": (lambda: policies.SoftmaxPolicy(), dict),
        "skills.policies.GaussianPolicy": (lambda: policies.GaussianPolicy(3, 2, hidden=(8,), seed=0), dict),
        "skills.gps.DistilledPolicy": (lambda: gps.DistilledPolicy(2, 1, [-1.0], [1.0], hidden=(4,)), dict),
    }
    cases |= {f"skillworks.tasks.kitchen.skills.{n}": (_kitchen(n), dict)
              for n in ("Approach", "Grasp", "Carry", "Place", "PushApproach", "Push")}
    return cases


def _learner_case(name: str) -> tuple[Callable[[], Any], Callable[[], dict]]:
    case = LEARNER_CASES[name]

    def make():
        env = case.env()
        return case.make(env).learn(env, total_steps=20)
    return make, case.code


def cases() -> dict[str, tuple[Callable[[], Any], Callable[[], dict]]]:
    return {name: _learner_case(name) for name in LEARNER_CASES} | _other_cases()


def test_every_class_on_the_base_has_a_case():
    assert set(saving_classes()) == set(cases())


def test_the_four_bases_are_one():
    from options.core.protocol import Learner
    from options.core.values import Estimator
    from options.regions import LogisticRegion
    from skills.base import Skill

    for cls in (Learner, Estimator, Skill, LogisticRegion):
        assert issubclass(cls, Checkpointable)
        assert "save" not in cls.__dict__ and "load" not in cls.__dict__, f"{cls.__name__} writes its own save/load"
    for name, cls in saving_classes().items():
        assert not any("save" in c.__dict__ or "load" in c.__dict__ for c in cls.__mro__ if c is not Checkpointable
                       and issubclass(c, Checkpointable)), f"{name} overrides save/load; give _get_state/_from_state"


def _same_state(a: Any, b: Any) -> None:
    config_a, arrays_a = a._checkpoint_state()
    config_b, arrays_b = b._checkpoint_state()
    assert json.loads(json.dumps(config_a)) == json.loads(json.dumps(config_b))    # as the file holds it
    assert sorted(arrays_a) == sorted(arrays_b)
    for key in arrays_a:
        np.testing.assert_array_equal(np.asarray(arrays_a[key]), np.asarray(arrays_b[key]), err_msg=key)


@pytest.mark.parametrize("name", sorted(cases()))
def test_save_load_round_trip_writes_one_file_and_gives_equal_state(name, tmp_path):
    make, code = cases()[name]
    obj = make()
    folder = tmp_path / "empty"
    folder.mkdir()
    path = obj.save(folder / "ckpt")
    assert [p.name for p in folder.iterdir()] == [path.name] == ["ckpt.npz"]
    cls = type(obj)
    loaded = cls.load(path, **code())
    assert type(loaded) is cls
    _same_state(obj, loaded)
    assert checkpoint.load(path)[0]["version"] == cls.version


def test_option_policy_gradient_writes_one_file_with_its_baseline(tmp_path):
    from options.core.values import TD0, Tabular
    from options.gradient import OptionPolicyGradient

    learner = OptionPolicyGradient(6, n_states=20, baseline=TD0(Tabular(20), alpha=0.1), seed=4)
    learner.baseline.weights[:] = np.arange(20.0)
    path = learner.save(tmp_path / "pg")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pg.npz"]
    meta, arrays = checkpoint.load(path)
    assert meta["version"] == 3 and meta["config"]["baseline"]["kind"] == "estimator.td0"
    np.testing.assert_array_equal(arrays["baseline/weights"], np.arange(20.0))
    assert OptionPolicyGradient.load(path).baseline.values().tolist() == list(np.arange(20.0))


def _version_2_pair(learner, path: Path) -> Path:
    """What version 2 wrote: the learner without its baseline's arrays, ``baseline: true``, and the baseline's own
    checkpoint in ``<name>.baseline.npz``."""
    meta, arrays = checkpoint.load(learner.save(path))
    config = dict(meta["config"]) | {"baseline": learner.baseline is not None}
    own = {k: v for k, v in arrays.items() if not k.startswith("baseline/")}
    out = checkpoint.save(path, meta["kind"], 2, config, own)
    if learner.baseline is not None:
        learner.baseline.save(path.with_name(path.name + ".baseline"))
    return out


@pytest.mark.parametrize("with_baseline", [False, True])
def test_a_version_2_option_policy_gradient_pair_still_loads(tmp_path, with_baseline):
    from options.core.values import MonteCarlo, Tabular
    from options.gradient import OptionPolicyGradient

    learner = OptionPolicyGradient(6, n_states=20, baseline=MonteCarlo(Tabular(20)) if with_baseline else None,
                                   seed=4)
    learner.policy.theta[...] = np.random.default_rng(0).normal(size=learner.policy.theta.shape)
    if with_baseline:
        learner.baseline.weights[:] = np.random.default_rng(1).normal(size=20)
    path = _version_2_pair(learner, tmp_path / "pg")
    assert sorted(p.name for p in tmp_path.iterdir()) == (["pg.baseline.npz", "pg.npz"] if with_baseline
                                                          else ["pg.npz"])
    for given in (path, tmp_path / "pg"):                # with or without the suffix
        loaded = OptionPolicyGradient.load(given)
        _same_state(learner, loaded)
    resaved = loaded.save(tmp_path / "again")            # saving again writes the one-file layout
    assert checkpoint.load(resaved)[0]["version"] == OptionPolicyGradient.version


def test_a_version_2_option_policy_gradient_without_its_second_file_names_it(tmp_path):
    from options.core.values import TD0, Tabular
    from options.gradient import OptionPolicyGradient

    learner = OptionPolicyGradient(6, n_states=20, baseline=TD0(Tabular(20), alpha=0.1), seed=4)
    path = _version_2_pair(learner, tmp_path / "pg")
    (tmp_path / "pg.baseline.npz").unlink()
    with pytest.raises(CheckpointError, match=r"written by version 2.*second file.*pg\.baseline\.npz.*missing"):
        OptionPolicyGradient.load(path)


def test_a_version_the_class_does_not_read_says_which_wrote_it(tmp_path):
    from options.gradient import OptionPolicyGradient
    from skills.dmp import DMP

    learner = OptionPolicyGradient(6, n_states=20, seed=4)
    meta, arrays = checkpoint.load(learner.save(tmp_path / "pg"))
    old = checkpoint.save(tmp_path / "old", meta["kind"], 1, meta["config"], arrays)
    with pytest.raises(CheckpointError, match=r"old\.npz: learner\.option_pg written by version 1; this is version 3"):
        OptionPolicyGradient.load(old)
    dmp = DMP(n_dims=1, n_basis=5)
    future = checkpoint.save(tmp_path / "future", "dmp", 7, dmp.config(), {"params": dmp.get_params()})
    with pytest.raises(CheckpointError, match="dmp written by version 7; this is version 1"):
        DMP.load(future)


def test_code_a_class_does_not_take_is_a_type_error_not_a_bad_file(tmp_path):
    from skills.dmp import DMP

    path = DMP(n_dims=1, n_basis=5).save(tmp_path / "dmp")
    with pytest.raises(TypeError, match="DMP.load"):
        DMP.load(path, features=len)


def test_the_shipped_trained_skills_load_as_they_are():
    kinds = {c.kind: c for c in saving_classes().values()}
    shipped = resources.files("skills.trained")
    files = sorted(p for p in Path(str(shipped)).rglob("*.npz"))
    assert len(files) >= 20
    for f in files:
        before = f.read_bytes()
        meta, _ = checkpoint.load(f)
        skill = kinds[meta["kind"]].load(f)
        assert skill.kind == meta["kind"] and skill.n_params > 0
        assert f.read_bytes() == before
