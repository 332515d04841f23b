"""The command lines of the README and the docs: every ``skillworks …`` (and ``python -m skillworks…``)
line of their fenced ``bash`` blocks, and how a test runs each one small.

A line is a list of shell words (comments dropped); ``a && b`` gives each part.  A line with a
``<placeholder>`` (``<head-ip>``) needs a real cluster: ``tests/test_ray_cluster.py`` runs those.
:func:`small` adds the settings that make a line quick (one seed, a few episodes) at the end of
its words, before any redirection, so they override the line's own.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
FENCE = re.compile(r"^```(?:bash|sh|shell|console)\n(.*?)^```", re.S | re.M)
PLACEHOLDER = re.compile(r"<[a-z][a-z-]*>")
REDIRECTS = (">", ">>", "|", "2>", "<")

SMALL: dict[str, list[str]] = {
    "hallway": ["--seeds", "1", "--episodes", "5"],
    "hallway --world continuous": ["--seeds", "1", "--episodes", "3", "--eval-episodes", "2"],
    "kitchen": ["--seeds", "1", "--episodes", "3", "--eval-every", "3", "--eval-episodes", "2", "--heldout-starts", "2"],
    "option-learning": ["--seeds", "1", "--intra-steps", "2000", "--eval-every", "1000", "--episodes", "5"],
    "option-critic": ["--seeds", "1", "--episodes", "100", "--duration-costs"],
    "course": ["--tasks", "particle", "--seeds", "1"],
    "ablate": ["--seeds", "1"],
    "sweep": ["--seeds", "1"],
}
"""Per command, the flags that make a documented line small (the last value of a flag wins)."""

NO_RUN_FLAGS = ("--help", "-h", "--list", "--print", "--version")
"""Flags after which a command prints and exits: nothing is made smaller, no run folder is written."""


@dataclass(frozen=True)
class Line:
    """One documented command: where it is, its shell words, and which command it is."""

    document: Path
    number: int                 # line number in the document
    words: tuple[str, ...]

    @property
    def command(self) -> str:
        """``hallway``, ``hallway --world continuous``, ``ablate``, … or ``sweep`` (``python -m skillworks.sweep``)."""
        words = self.words
        if words[0] == "python":
            return words[2].removeprefix("skillworks.") if len(words) > 2 else ""
        name = words[1] if len(words) > 1 and not words[1].startswith("-") else ""
        if name == "hallway" and "continuous" in words and "--world" in words:
            return "hallway --world continuous"
        return name

    @property
    def prints_only(self) -> bool:
        return any(w in NO_RUN_FLAGS for w in self.words) or (self.command == "bench" and "--list" in self.words)

    @property
    def has_placeholder(self) -> bool:
        return any(PLACEHOLDER.search(w) for w in self.words)

    def option(self, flag: str) -> str | None:
        """The value given to ``flag`` on this line (``None``: not given)."""
        words = list(self.command_words())
        return words[words.index(flag) + 1] if flag in words[:-1] else None

    def command_words(self) -> tuple[str, ...]:
        """The words before any redirection."""
        for i, word in enumerate(self.words):
            if word in REDIRECTS:
                return self.words[:i]
        return self.words

    def redirect_target(self) -> str | None:
        words = self.words
        return next((words[i + 1] for i, w in enumerate(words[:-1]) if w in (">", ">>")), None)

    def __str__(self) -> str:
        return f"{self.document.relative_to(ROOT)}:{self.number}: {shlex.join(self.words)}"


def cli_lines(documents: list[Path] = DOCUMENTS) -> list[Line]:
    """Every ``skillworks …`` / ``python -m skillworks…`` command of the documents' shell blocks, in order."""
    out = []
    for document in documents:
        text = document.read_text(encoding="utf-8")
        for block in FENCE.finditer(text):
            first = text.count("\n", 0, block.start(1)) + 1
            for offset, raw in enumerate(block.group(1).splitlines()):
                words = shlex.split(raw, comments=True)
                parts: list[list[str]] = [[]]
                for word in words:
                    if word == "&&":
                        parts.append([])
                    else:
                        parts[-1].append(word)
                for part in parts:
                    if part and (part[0] == "skillworks" or part[:3] == ["python", "-m", "skillworks.sweep"]):
                        out.append(Line(document, first + offset, tuple(part)))
    return out


def small(line: Line) -> list[str]:
    """``line``'s words with :data:`SMALL`'s settings for its command added before any redirection."""
    head = list(line.command_words())
    tail = list(line.words[len(head):])
    extra = [] if line.prints_only or "--summarize" in head else SMALL.get(line.command, [])
    return head + extra + tail
