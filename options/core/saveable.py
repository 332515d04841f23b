"""The one save/load base of Skillworks: :class:`Checkpointable`.

Every object that saves — learners, value estimators, skills and policies, learned
regions — derives from :class:`Checkpointable` and gives only its state::

    class Thing(Checkpointable):
        kind, version = "thing", 1

        def _get_state(self):                              # -> (JSON config, numeric arrays)
            return {"n": self.n}, {"table": self.table}

        @classmethod
        def _from_state(cls, config, arrays, **code):      # code: what load(path, **code) was given
            ...

``save(path)`` and ``load(path, **code)`` are written once, here: ``save`` writes ONE
file of the :mod:`options.core.checkpoint` format (``kind``, ``version``, config, arrays);
``load`` checks the kind and the version, checks the config's sizes before anything is
built, and turns every failure of a tampered file into a
:class:`~options.core.checkpoint.CheckpointError` naming the file.  Code (feature maps,
options, environments) is never saved; it is passed again to ``load`` as keywords.

Parts that save themselves (a learner's baseline) ride inside their owner's file:
:func:`embed` puts a part's state under a prefix (``baseline/weights``) and
:func:`embedded` rebuilds it.  A class that still reads an older layout lists that
version in ``reads`` and turns it into the current one in :meth:`Checkpointable._upgrade`;
any other version is refused with ``written by version N; this is version M``.
"""

from __future__ import annotations

import inspect
import os
from abc import ABC, abstractmethod
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from . import checkpoint

__all__ = ["Checkpointable", "embed", "embedded", "LOAD_ERRORS"]

#: What a loader may raise on a tampered config or arrays; :meth:`Checkpointable.load` turns each into a
#: :class:`~options.core.checkpoint.CheckpointError`.
LOAD_ERRORS = (KeyError, TypeError, ValueError, IndexError, RuntimeError, AttributeError, OSError,
               OverflowError, ZeroDivisionError)


class Checkpointable(ABC):
    """The base of everything that saves: ``kind``, ``version``, the state methods, and save/load once.

    Subclasses set ``kind`` (the checkpoint kind) and ``version`` (of their layout), and implement
    :meth:`_get_state` and :meth:`_from_state`.  ``reads`` lists older versions that
    :meth:`_upgrade` still turns into the current layout.
    """

    kind: ClassVar[str] = ""
    version: ClassVar[int] = 1
    reads: ClassVar[tuple[int, ...]] = ()
    """Older versions :meth:`load` still reads (through :meth:`_upgrade`)."""

    # ------------------------------------------------------------------ what a subclass gives
    @abstractmethod
    def _get_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """``(config, arrays)``: JSON-serialisable config and named numeric arrays — all :meth:`_from_state` needs
        besides code."""

    @classmethod
    @abstractmethod
    def _from_state(cls, config: dict[str, Any], arrays: dict[str, np.ndarray], **code: Any) -> Checkpointable:
        """Rebuild an object from :meth:`_get_state`'s output and the code passed to :meth:`load`."""

    @classmethod
    def _upgrade(cls, version: int, config: dict[str, Any], arrays: dict[str, np.ndarray],
                 path: Path | None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """Turn the state of an older ``version`` (one in :attr:`reads`) into the current layout.

        ``path`` is the file being read (``None`` for an embedded part).  The default reads nothing old.
        """
        raise checkpoint.CheckpointError(f"no upgrade from version {version}")

    # ------------------------------------------------------------------ hooks of intermediate bases
    def _checkpoint_state(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        """What :meth:`save` writes; a base adds its own state here (the learner's counters, …)."""
        return self._get_state()

    @classmethod
    def _restore(cls, config: dict[str, Any], arrays: dict[str, np.ndarray], **code: Any) -> Checkpointable:
        """Inverse of :meth:`_checkpoint_state`: sizes checked before anything is built, then :meth:`_from_state`."""
        checkpoint.check_sizes(config)
        return cls._from_state(config, arrays, **code)

    # ------------------------------------------------------------------ save / load, once
    def save(self, path: str | os.PathLike) -> Path:
        """Write ``self`` to ONE file, ``path`` (``.npz`` appended if missing); returns the file written."""
        config, arrays = self._checkpoint_state()
        return checkpoint.save(path, self.kind, self.version, config, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike, **code: Any) -> Any:
        """An object saved by :meth:`save`; code it needs (``features=``, ``options=``, ``env=``) as keywords.

        A file of another kind, of a version this class does not read, or whose config or arrays do not
        describe a ``cls`` raises :class:`~options.core.checkpoint.CheckpointError`.
        """
        cls._check_code(code)                               # before the file is read
        meta, arrays = checkpoint.load(path, kind=cls.kind)
        return cls._from_checkpoint(path, meta, arrays, **code)

    @classmethod
    def _from_checkpoint(cls, path: str | os.PathLike, meta: dict[str, Any], arrays: dict[str, np.ndarray],
                         **code: Any) -> Any:
        """:meth:`load` after the file is read (``meta`` and ``arrays`` from :func:`checkpoint.load`); loaders
        that dispatch on the file's kind (``load_estimator``) call it on the class they picked."""
        cls._check_code(code)
        path = _stored(Path(path))
        try:
            return cls._rebuild(meta["version"], dict(meta["config"]), arrays, path, **code)
        except checkpoint.CheckpointError as e:
            if str(e).startswith(str(path)):
                raise
            raise checkpoint.CheckpointError(f"{path}: does not describe a {cls.__name__} ({e})") from None
        except LOAD_ERRORS as e:
            raise checkpoint.CheckpointError(f"{path}: does not describe a {cls.__name__} "
                                             f"({type(e).__name__}: {e})") from None

    @classmethod
    def _rebuild(cls, version: Any, config: dict[str, Any], arrays: dict[str, np.ndarray], path: Path | None,
                 **code: Any) -> Any:
        if version != cls.version:
            if not checkpoint.is_int(version) or version not in cls.reads:
                where = f"{path}: " if path is not None else ""
                raise checkpoint.CheckpointError(
                    f"{where}{cls.kind} written by version {version!r}; this is version {cls.version} "
                    f"(reads {sorted({cls.version, *cls.reads})})")
            config, arrays = cls._upgrade(version, config, arrays, path)
        return cls._restore(config, arrays, **code)

    @classmethod
    def _check_code(cls, code: dict[str, Any]) -> None:
        """A keyword ``_from_state`` does not take is the caller's mistake (a ``TypeError``), not the file's."""
        try:
            inspect.signature(cls._from_state).bind({}, {}, **code)
        except TypeError as e:
            raise TypeError(f"{cls.__name__}.load: {e}") from None


def _stored(path: Path) -> Path:
    """The file :func:`checkpoint.load` reads for ``path`` (``.npz`` appended where only that exists)."""
    if not path.exists() and path.with_name(path.name + ".npz").exists():
        return path.with_name(path.name + ".npz")
    return path


def embed(part: Checkpointable, prefix: str) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """A part's state for its owner's file: ``({"kind", "version", "config"}, {f"{prefix}/{name}": array})``."""
    config, arrays = part._checkpoint_state()
    return ({"kind": part.kind, "version": part.version, "config": config},
            {f"{prefix}/{name}": a for name, a in arrays.items()})


def embedded(classes: Mapping[str, type[Checkpointable]], config: Any, arrays: dict[str, np.ndarray], prefix: str,
             **code: Any) -> Any:
    """Inverse of :func:`embed`: the part whose kind picks its class from ``classes`` (kind → class)."""
    if not (isinstance(config, dict) and isinstance(config.get("kind"), str) and isinstance(config.get("config"), dict)
            and checkpoint.is_int(config.get("version"))):
        raise checkpoint.CheckpointError(f"the {prefix} config needs a string kind, an integer version "
                                         f"and a config object")
    cls = classes.get(config["kind"])
    if cls is None:
        raise checkpoint.CheckpointError(f"the {prefix} is a {config['kind']!r}, one of {sorted(classes)} expected")
    start = f"{prefix}/"
    own = {k[len(start):]: v for k, v in arrays.items() if k.startswith(start)}
    cls._check_code(code)
    return cls._rebuild(config["version"], dict(config["config"]), own, None, **code)
