"""A griffe extension for the documentation site: the package's docstrings, written as plain text, made Markdown.

The docstrings use Sphinx roles (``:class:`X```, ``:func:`X```) and write units in square brackets next to
other brackets (``[u, v, r] [m/s, m/s, rad/s]``), which Markdown would read as a reference link. This extension
rewrites each docstring before mkdocstrings renders it, leaving the source untouched:

* a role ``:kind:`target``` becomes the code span ``target``;
* an opening bracket that directly follows a closing one (``] [`` or ``][``) is escaped, so it stays text.

Code (backtick spans, and indented literal blocks after a line ending in ``::``) is left as written.
mkdocs.yml loads it with ``extensions: [tools/griffe_docstrings.py]``.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|attr|data|obj|exc|const):`~?([^`]+)`")
_ADJACENT = re.compile(r"\](\s?)\[")


def _prose(text: str) -> str:
    """Rewrite one line of prose, skipping its backtick spans."""
    text = _ROLE.sub(lambda m: f"`{m.group(1)}`", text)
    parts = text.split("`")
    for i in range(0, len(parts), 2):  # even pieces are outside code spans
        parts[i] = _ADJACENT.sub(lambda m: "]" + m.group(1) + "\\[", parts[i])
    return "`".join(parts)


def markdown_docstring(text: str) -> str:
    """The docstring ``text`` with roles turned into code spans and adjacent brackets escaped."""
    out: list[str] = []
    literal_above: int | None = None  # the indent of the line ending in "::" whose literal block we are in
    for line in text.split("\n"):
        indent = len(line) - len(line.lstrip())
        if literal_above is not None and line.strip() and indent <= literal_above:
            literal_above = None
        if literal_above is not None:
            out.append(line)
            continue
        out.append(_prose(line))
        if line.rstrip().endswith("::"):
            literal_above = indent
    return "\n".join(out)


class PlainDocstrings(griffe.Extension):
    """Rewrite every object's docstring with :func:`markdown_docstring` as it is loaded."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = markdown_docstring(obj.docstring.value)
