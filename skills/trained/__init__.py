"""The shipped trained skills: package data of ``skills.trained``, found with :mod:`importlib.resources`.

``kitchen_<mode>_<kind>.npz`` and ``kitchen_<mode>.json``
    the kitchen skills' gains (:mod:`skillworks.tasks.kitchen.skills`) and how they were trained;
``four_rooms/<kind>_<i>.npz`` and ``four_rooms/<kind>.json``
    the eight continuous hallway skills of the pymunk four rooms and their training record.

Nothing writes here: training writes to a run folder (or a folder the user names), and
:func:`source` reads from such a folder in place of the shipped skills.
"""

from __future__ import annotations

import json
import os
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar
from collections.abc import Callable

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable

__all__ = ["source", "load", "read_json"]

T = TypeVar("T")


def source(directory: str | os.PathLike | None = None) -> Traversable:
    """Where trained skills are read from: ``directory`` when given, else the shipped ones."""
    return Path(directory) if directory is not None else resources.files(__name__)


def load(file: Traversable, loader: Callable[[Path], T]) -> T:
    """``loader(path)`` on a real file path of ``file`` (a temporary copy when the package is zipped)."""
    if not file.is_file():
        raise FileNotFoundError(f"no trained skill file {file}")
    with resources.as_file(file) as path:
        return loader(path)


def read_json(file: Traversable) -> dict[str, Any]:
    """The JSON record next to trained skills (``{}`` when there is none)."""
    return json.loads(file.read_text(encoding="utf-8")) if file.is_file() else {}
