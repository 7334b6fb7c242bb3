"""A Griffe extension for the API reference: reStructuredText bits of docstrings as Markdown.

qdmod's docstrings are NumPy style with Sphinx roles (``:class:`~qdmod.Task```) and
literal-block markers (``::``). mkdocstrings renders docstrings as Markdown, where both
would show as typed. This extension rewrites them when the docs are built (the source
is untouched):

* ``:role:`~pkg.mod.Name``` becomes ```Name```, ``:role:`pkg.mod.Name``` becomes
  ```pkg.mod.Name``` and ``:role:`title <target>``` becomes ```title```;
* a line ``::`` is dropped and a trailing ``::`` becomes ``:`` (the indented block
  after it is a Markdown code block already);
* a NumPy entry naming several parameters or attributes at once (``lower, upper :
  float``) becomes one entry per name, each with the description, so that each gets
  its own type and default from the signature.

Loaded by ``mkdocs.yml`` (``plugins.mkdocstrings.handlers.python.options.extensions``).
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_GROUPED = re.compile(r"^(\s*)(\w+(?:\s*,\s*\w+)+)(\s*:.*)?$")
_SPLIT_SECTIONS = {"parameters", "other parameters", "attributes"}
_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|data|mod|exc|obj|const|term):`([^`]+)`")
_TITLED = re.compile(r"^(.*?)\s*<[^<>]+>$")


def _role_text(match: re.Match[str]) -> str:
    """The text Sphinx would show for one role, as inline code."""
    content = match.group(1).strip()
    titled = _TITLED.match(content)
    if titled:
        return f"`{titled.group(1)}`"
    if content.startswith("~"):
        return f"`{content[1:].rsplit('.', 1)[-1]}`"
    return f"`{content}`"


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _in_body(lines: list[str], i: int, width: int) -> bool:
    """Whether line ``i`` belongs to the description of an entry indented ``width``."""
    if i >= len(lines):
        return False
    if lines[i].strip():
        return _indent(lines[i]) > width
    return i + 1 < len(lines) and _indent(lines[i + 1]) > width  # a blank line inside


def split_grouped(lines: list[str]) -> list[str]:
    """Entries ``a, b : T`` of Parameters / Attributes sections, one per name."""
    out: list[str] = []
    section = ""
    i = 0
    while i < len(lines):
        line = lines[i]
        following = lines[i + 1] if i + 1 < len(lines) else ""
        if following.strip() and set(following.strip()) == {"-"} and line.strip():
            section = line.strip().lower()
        grouped = _GROUPED.match(line) if section in _SPLIT_SECTIONS else None
        if grouped is None:
            out.append(line)
            i += 1
            continue
        indent, names, kind = grouped.group(1), grouped.group(2), grouped.group(3) or ""
        body = []
        i += 1
        while _in_body(lines, i, len(indent)):
            body.append(lines[i])
            i += 1
        for name in (n.strip() for n in names.split(",")):
            out += [f"{indent}{name}{kind}", *body]
    return out


def markdown(text: str) -> str:
    """``text`` with Sphinx roles, ``::`` markers and grouped entries rewritten."""
    text = _ROLE.sub(_role_text, text)
    lines = []
    for line in text.split("\n"):
        stripped = line.rstrip()
        if stripped.strip() == "::":
            continue
        if stripped.endswith("::"):
            line = stripped[:-1]
        lines.append(line)
    return "\n".join(split_grouped(lines))


class RstToMarkdown(griffe.Extension):
    """Rewrites every docstring once all objects are loaded."""

    def on_object(self, *, obj: griffe.Object, loader: griffe.GriffeLoader,
                  **kwargs: Any) -> None:
        """Rewrites ``obj``'s docstring in place."""
        if obj.docstring is not None:
            obj.docstring.value = markdown(obj.docstring.value)
