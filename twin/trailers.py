"""Which trailers the twin knows: every folder ``NAME/NAME.xml`` whose MJCF has a top body ``tow_bar``
(the attachment rule of docs/adding-a-trailer.md), found in the shipped assets (``assets/mjcf``) and
in the folders named by ``$TRAILER_TWIN_TRAILERS`` (``os.pathsep``-separated, each holding trailer
folders). Nothing keeps a hand-written list: ``python -m twin new-trailer`` writes a folder and every
command finds it. A name found twice is the shipped one (or the first folder's).

Reads the XML only (no MuJoCo import), once per process: ``twin.TRAILERS`` is computed at import.
"""

from __future__ import annotations

import functools
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

from twin.names import ASSETS_DIR, RATED_PAYLOAD

ENV = "TRAILER_TWIN_TRAILERS"
TOW_BAR = "tow_bar"  # the top body every trailer MJCF attaches by (twin.compose)
NAME_RE = re.compile(r"[a-z][a-z0-9_]*")  # a trailer name: a lower-case Python identifier


def search_dirs() -> list[Path]:
    """The shipped assets folder, then each folder of ``$TRAILER_TWIN_TRAILERS``."""
    extra = [Path(p).expanduser() for p in os.environ.get(ENV, "").split(os.pathsep) if p.strip()]
    return [ASSETS_DIR, *extra]


def is_trailer_mjcf(path: Path) -> bool:
    """``path`` parses as MJCF with a top-level body ``tow_bar``."""
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError):
        return False
    world = root.find("worldbody")
    return world is not None and any(b.get("name") == TOW_BAR for b in world.findall("body"))


def not_a_trailer(name: str) -> str | None:
    """Why a folder ``NAME/NAME.xml`` in the search folders is not taken for a trailer (one line), or None when
    there is no such folder (or it is one)."""
    for root in search_dirs():
        xml = root / name / f"{name}.xml"
        if not xml.is_file():
            continue
        try:
            world = ET.parse(xml).getroot().find("worldbody")
        except ET.ParseError as exc:
            return f"{xml}: not well-formed XML ({exc})"
        except OSError as exc:
            return f"{xml}: {exc.strerror or exc}"
        if world is None or not any(b.get("name") == TOW_BAR for b in world.findall("body")):
            return f"{xml}: no top body {TOW_BAR!r} (docs/adding-a-trailer.md), so not a trailer"
        return None
    return None


def discover(dirs: list[Path] | None = None) -> dict[str, Path]:
    """Trailer name -> its MJCF file, sorted by name."""
    found: dict[str, Path] = {}
    for root in search_dirs() if dirs is None else dirs:
        if not root.is_dir():
            continue
        for sub in sorted(root.iterdir()):
            xml = sub / f"{sub.name}.xml"
            if NAME_RE.fullmatch(sub.name) and sub.name not in found and xml.is_file() and is_trailer_mjcf(xml):
                found[sub.name] = xml
    return dict(sorted(found.items()))


FILES: dict[str, Path] = discover()


def trailer_file(trailer: str) -> Path:
    """The trailer's MJCF: a found folder (:data:`FILES`), else where the shipped assets would hold it."""
    return FILES.get(trailer, ASSETS_DIR / trailer / f"{trailer}.xml")


@functools.cache
def rated_payload_kg(trailer: str) -> float:
    """The trailer's rated payload (kg): ``<numeric name="rated_payload_kg">`` of its MJCF, read from
    the file without compiling it. Raises KeyError when the trailer's MJCF has none."""
    path = trailer_file(trailer)
    for el in ET.parse(path).getroot().iter("numeric"):
        if el.get("name") == RATED_PAYLOAD:
            return float(str(el.get("data", "")).split()[0])
    raise KeyError(f"{path}: no <numeric name={RATED_PAYLOAD!r}> (every trailer states its rated payload)")
