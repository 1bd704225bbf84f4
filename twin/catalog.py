"""What ships with the twin, each with a one-line description read from where it is described:
trailers (their asset README's title line, the rating from their MJCF), terrains (the scenes README)
and scenarios (their ``description`` field). ``python -m twin list trailers|terrains|scenarios`` and
``trailer-twin list ...`` print them; nothing here re-types a description or a number.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from twin import TERRAINS, TRAILERS
from twin.names import ASSETS_DIR
from twin.trailers import rated_payload_kg, trailer_file


@dataclass(frozen=True)
class Entry:
    name: str
    description: str
    detail: str = ""  # a short column between name and description (rating, trailer and payload)


def _readme_title(trailer: str) -> str:
    """``# NAME — what it is`` (the first line of the trailer's README) -> ``what it is``."""
    path = trailer_file(trailer).parent / "README.md"
    try:
        first = path.read_text(encoding="utf-8").splitlines()[0]
    except (OSError, IndexError):
        return "(no README)"
    head, sep, tail = first.lstrip("# ").partition(" — ")
    return tail.strip() if sep else head.strip()


def trailers() -> list[Entry]:
    return [Entry(t, _readme_title(t), f"rated {rated_payload_kg(t):g} kg") for t in TRAILERS]


def terrains() -> list[Entry]:
    """From the scenes README's ``- `NAME.xml`: first sentence. ...`` bullets."""
    try:
        text = (ASSETS_DIR / "scenes" / "README.md").read_text(encoding="utf-8")
    except OSError:
        text = ""
    out = []
    for name in TERRAINS:
        m = re.search(rf"^- `{re.escape(name)}\.xml`: (.+?)(?:\. |\.$|$)", text, re.MULTILINE)
        out.append(Entry(name, m.group(1).strip() if m else "(not described in assets/mjcf/scenes/README.md)"))
    return out


def scenarios() -> list[Entry]:
    """Every shipped scenario (``scenarios/*.toml``), parsed and validated as ``nav run`` would."""
    # lazy: the scenario reader imports the twin's config (and MuJoCo); `list trailers` needs neither
    from twin import registry, scenario

    out = []
    for name in registry.SCENARIOS:
        try:
            sc = registry.SCENARIOS.config(name)
        except scenario.ScenarioError as exc:
            out.append(Entry(name, f"(unreadable: {exc})"))
            continue
        out.append(Entry(name, sc.description or "(no description)", f"{sc.trailer}, {sc.payload_kg:g} kg"))
    return out


def format_entries(entries: list[Entry]) -> str:
    """One line per entry: name, detail, description, in aligned columns."""
    if not entries:
        return ""
    w_name = max(len(e.name) for e in entries)
    w_detail = max(len(e.detail) for e in entries)
    rows = []
    for e in entries:
        detail = f"{e.detail:<{w_detail}}  " if w_detail else ""
        rows.append(f"{e.name:<{w_name}}  {detail}{e.description}".rstrip())
    return "\n".join(rows) + "\n"


LISTS = {"trailers": trailers, "terrains": terrains, "scenarios": scenarios}
