"""Griffe extension: render Sphinx cross-reference roles in docstrings as mkdocstrings autorefs.

``:class:`X` ``, ``:meth:`X.y` ``, ``:func:`~pkg.mod.f` `` (and ``:mod:``, ``:attr:``, ``:data:``,
``:exc:``, ``:obj:``) become ``<autoref identifier="<full path>" optional>`` elements, the markup
mkdocs-autorefs resolves after rendering: a link where the target is on the site, plain code
otherwise (``optional``: no warning).  Names are resolved in the docstring owner's scope.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:class|meth|func|mod|attr|data|exc|obj|const):`(~?)(\.?[\w.]+)(?:\(\))?`")


def resolve(obj: griffe.Object, name: str) -> str:
    """The full path of dotted ``name`` as seen from ``obj`` (``.x``: a sibling module), or ``name`` itself."""
    if name.startswith("."):
        module = obj.module
        return (module.path if module.is_init_module else module.parent.path) + name
    head, _, tail = name.partition(".")
    scope: griffe.Object | None = obj
    while scope is not None:
        try:
            path = scope.resolve(head)
        except (griffe.NameResolutionError, AttributeError):
            scope = scope.parent
            continue
        return f"{path}.{tail}" if tail else path
    return name


class SphinxRoles(griffe.Extension):
    """Rewrite the roles of every docstring of the loaded package (see the module docstring)."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        stack: list[griffe.Object] = [pkg]
        while stack:
            obj = stack.pop()
            if obj.docstring is not None:
                obj.docstring.value = ROLE.sub(lambda m, obj=obj: self.markup(obj, m), obj.docstring.value)
            stack.extend(m for m in obj.members.values() if not m.is_alias)

    @staticmethod
    def markup(obj: griffe.Object, match: re.Match) -> str:
        short, name = match.groups()
        title = name.rsplit(".", 1)[-1] if short else name
        return f'<autoref identifier="{resolve(obj, name)}" optional><code>{title}</code></autoref>'
