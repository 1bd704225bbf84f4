"""Parameter tables (parameter, type, default, unit, meaning) rendered from config dataclasses.

The meaning of a field is its declared :func:`ttutil.fields.param` help; a plain field falls back to
its comment in the source (the one on its line, else the comment block right above it or above the
group of fields it opens, without a blank line in between). The unit is the declared one, else read
from the name's suffix (``_m_s`` -> m/s, ``_s`` -> s, ...). ``trailer_twin.paramtable`` lists the
component configs and writes ``docs/parameters.md``; a test checks that the file and the configs agree.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import io
import re
import textwrap
import tokenize
from dataclasses import dataclass
from typing import Any

from ttutil.fields import spec_of

__all__ = ["Row", "comment_meanings", "render_section", "rows"]

# name suffix -> unit, longest first
_SUFFIX_UNITS: tuple[tuple[str, str], ...] = (
    ("_m_s2", "m/s^2"),
    ("_rad_s", "rad/s"),
    ("_m_s", "m/s"),
    ("_kg", "kg"),
    ("_hz", "Hz"),
    ("_rad", "rad"),
    ("_deg", "deg"),
    ("_ms", "ms"),
    ("_m", "m"),
    ("_s", "s"),
    ("_n", "N"),
)


@dataclass(frozen=True)
class Row:
    name: str
    type: str
    default: str
    unit: str
    meaning: str


_ABBREV = re.compile(r"(?:\b(?:Sec|eq|Eq|Fig|e\.g|i\.e|vs|cf|approx|no)|\d)\.$")


def _first_sentence(text: str, limit: int = 200) -> str:
    """The first sentence of ``text`` (not cut at "Sec." / "eq." / "e.g."), at most ``limit`` characters."""
    text = " ".join(text.split())
    for m in re.finditer(r"\. (?=[A-Z(])", text):
        if not _ABBREV.search(text[: m.start() + 1]):
            text = text[: m.start() + 1]
            break
    return text if len(text) <= limit else text[: limit - 3].rstrip() + "..."


def comment_meanings(cls: type) -> dict[str, str]:
    """Each class-level field's comment in ``cls``'s source (see the module docstring)."""
    try:
        src = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    comments: dict[int, str] = {}  # line -> comment text
    code_lines: set[int] = set()
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string.lstrip("#").strip()
        elif tok.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT, tokenize.ENDMARKER):
            code_lines.update(range(tok.start[0], tok.end[0] + 1))
    lines = src.splitlines()
    body = ast.parse(src).body[0]
    out: dict[str, str] = {}
    group = ""  # the comment block above the current group of fields
    for node in getattr(body, "body", []):
        if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
            group = ""
            continue
        span = range(node.lineno, (node.end_lineno or node.lineno) + 1)
        own = " ".join(comments[ln] for ln in span if ln in comments)
        above: list[str] = []
        ln = node.lineno - 1
        while ln >= 1 and ln in comments and ln not in code_lines:
            above.insert(0, comments[ln])
            ln -= 1
        block = " ".join(c for c in above if not c.startswith("---"))
        if block:
            group = block
        elif ln >= 1 and not lines[ln - 1].strip():
            group = ""  # a blank line ends the group
        out[node.target.id] = own or block or group
    return out


def _annotation(cls: type) -> dict[str, str]:
    try:
        body = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0]
    except (OSError, TypeError, SyntaxError):
        return {}
    return {
        n.target.id: ast.unparse(n.annotation)
        for n in getattr(body, "body", [])
        if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name)
    }


def _default_text(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        v: Any = f.default
    elif f.default_factory is not dataclasses.MISSING:
        v = f.default_factory()
    else:
        return "(required)"
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        text = repr(v)  # a short record in full, a long one by its type (its own table)
        return text if len(text) <= 60 else f"{type(v).__name__}(...)"
    if hasattr(v, "value") and isinstance(getattr(v, "value", None), str | int):  # an enum member
        v = v.value
    return repr(v)


def _unit(name: str) -> str:
    for suffix, unit in _SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    return ""


def rows(cls: type) -> list[Row]:
    """One :class:`Row` per field of the dataclass ``cls``."""
    comments = comment_meanings(cls)
    notes = _annotation(cls)
    out = []
    for f in dataclasses.fields(cls):
        spec = spec_of(f)
        meaning = (spec.help if spec else "") or comments.get(f.name, "")
        unit = (spec.unit if spec else "") or _unit(f.name)
        out.append(Row(f.name, notes.get(f.name, str(f.type)), _default_text(f), unit, _first_sentence(meaning)))
    return out


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def render_section(title: str, cls: type, intro: str = "") -> str:
    """A ``## title`` section with the table of ``cls`` (Markdown)."""
    head = f"## {title}\n\n`{cls.__module__}.{cls.__qualname__}`" + (f": {intro}" if intro else "") + "\n\n"
    table = ["| parameter | type | default | unit | meaning |", "| --- | --- | --- | --- | --- |"]
    for r in rows(cls):
        table.append(
            f"| `{r.name}` | `{_cell(r.type)}` | `{_cell(r.default)}` | {_cell(r.unit)} | {_cell(r.meaning)} |"
        )
    return head + "\n".join(table) + "\n"
