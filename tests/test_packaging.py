"""Packaging: what pyproject.toml declares (Python, caps, classifiers, markers) and the sweep's TOML round trip."""

from __future__ import annotations

import tomllib
from pathlib import Path

import tomli_w

from skillworks.sweep import SweepSpec, load_spec

ROOT = Path(__file__).resolve().parent.parent
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
PACKAGES = ("worlds", "options", "skills", "skillworks")


def spec_dict() -> dict:
    return {"name": "round-trip", "example": "tests.test_sweep:run", "seeds": [0, 3, 7], "seed_field": "seed",
            "retries": 1, "base": {"episodes": 6, "sizes": [1, 2], "mode": "down"},
            "variants": {"plain": {}, "A+H": {"drift": 0.25}, "v1.x": {"mode": "up", "fail": "é \"quoted\""}}}


def test_tomli_w_round_trips_a_spec():
    spec = spec_dict()
    assert tomllib.loads(tomli_w.dumps(spec)) == spec


def test_spec_to_toml_reads_back_to_the_same_spec(tmp_path):
    for data in (spec_dict(), {k: v for k, v in spec_dict().items() if k != "name"}):
        spec = SweepSpec.from_dict(data)
        text = spec.to_toml(header="generated for a test")
        assert text.startswith("# generated for a test\n")
        path = tmp_path / "spec.toml"
        path.write_text(text, encoding="utf-8")
        assert load_spec(path) == spec
        assert tomllib.loads(text) == {k: v for k, v in spec.to_dict().items() if v is not None}


def test_requires_python_matches_tomllib_and_the_classifiers():
    assert PROJECT["requires-python"] == ">=3.11"           # tomllib is 3.11+; no tomli fallback
    versions = {c.rsplit(" :: ", 1)[1] for c in PROJECT["classifiers"]
                if c.startswith("Programming Language :: Python :: 3.")}
    assert versions == {"3.11"}                              # what CI tests
    assert {"Typing :: Typed", "Intended Audience :: Science/Research",
            "Topic :: Scientific/Engineering :: Artificial Intelligence"} <= set(PROJECT["classifiers"])
    # PEP 639: the SPDX expression replaces "License ::" classifiers (setuptools refuses both together).
    assert PROJECT["license"] == "MIT" and PROJECT["license-files"] == ["LICENSE"]
    assert not [c for c in PROJECT["classifiers"] if c.startswith("License ::")]
    assert "MIT License" in (ROOT / "LICENSE").read_text(encoding="utf-8")


def test_caps_on_the_majors_known_to_break_and_none_on_torch():
    deps = {d.split(">")[0].split("<")[0].split("=")[0].strip(): d for d in PROJECT["dependencies"]}
    assert deps["pymunk"] == "pymunk>=6.6,<8"                # 6.x: what gym-pusht (the pusht extra) allows
    assert deps["gymnasium"] == "gymnasium>=1.0,<2"
    assert deps["numpy"] == "numpy>=1.26,<3"
    assert deps["torch"] == "torch>=2.2"
    assert deps["tomli-w"] == "tomli-w>=1.0"


def test_the_field_task_extras_are_tested():
    extras = PROJECT["optional-dependencies"]
    assert extras["pusht"] == ["gym-pusht>=0.1.5"] and extras["minigrid"] == ["minigrid>=3,<4"]
    assert set(extras["pusht"] + extras["minigrid"]) <= set(extras["test"])    # CI's environment holds both


def test_every_package_has_a_typed_marker_declared_as_package_data():
    package_data = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"][
        "package-data"]
    for package in PACKAGES:
        assert (ROOT / package / "py.typed").is_file(), package
        assert "py.typed" in package_data[package], package
