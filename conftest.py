"""Run every ```python block of README.md and docs/*.md as a test (Sybil).

Each block runs on its own, in a fresh namespace and a fresh temporary working directory,
so a block passes only if it runs as pasted.  A block meant to be partial is preceded by
``<!-- skip: next -->`` (Sybil's skip directive), which pytest reports as skipped.
Blocks fenced as ``bash``/``text``/``toml`` are not run.
"""

from __future__ import annotations

import os
import tempfile

from sybil import Sybil
from sybil.evaluators.python import PythonEvaluator
from sybil.parsers.markdown import CodeBlockParser, SkipParser

_python = PythonEvaluator()


def _fresh(example):
    """Evaluate one block with an empty namespace inside its own temporary directory."""
    example.namespace.clear()
    old = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="skillworks-doc-") as tmp:
        os.chdir(tmp)
        try:
            return _python(example)
        finally:
            os.chdir(old)


pytest_collect_file = Sybil(
    parsers=[CodeBlockParser(language="python", evaluator=_fresh), SkipParser()],
    patterns=["README.md", "docs/*.md", "docs/**/*.md"],
).pytest()
