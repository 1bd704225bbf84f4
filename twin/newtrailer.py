"""``python -m twin new-trailer NAME --like TEMPLATE [--dir DIR]``: a new trailer folder ``DIR/NAME/`` (default
DIR: the shipped assets, ``assets/mjcf`` in a checkout) holding ``NAME.xml``, the template's MJCF with its names
adapted, and ``README.md``, a table of every parameter with its value (read from the compiled template, as
``python -m twin info`` reads it) and an empty source slot to fill. :mod:`twin.trailers` finds the folder: no list
to edit. The folder appears whole or not at all (written beside it under a hidden name, then renamed).
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from twin import TRAILERS
from twin import names as tn
from twin.compose import compile_model, static_loads_n
from twin.config import TwinConfig
from twin.errors import TwinConfigError
from twin.params import params_from_model
from twin.trailers import ENV, NAME_RE, search_dirs, trailer_file
from twin.tyre import castor_tyres

SOURCE_SLOT = "TODO: source"
DEFAULT_TEMPLATE = "luggage_cart"


def check_new_name(name: str, like: str, dest: Path) -> Path:
    """The folder to write, or TwinConfigError (one line) for a bad name, template or destination."""
    if not NAME_RE.fullmatch(name):
        raise TwinConfigError(
            f"{name!r} is not a trailer name: lower-case letters, digits and _, starting with a letter (my_cart)"
        )
    if like not in TRAILERS:
        raise TwinConfigError(f"unknown template --like {like!r} (one of: {', '.join(TRAILERS)})")
    if name in TRAILERS:
        raise TwinConfigError(f"trailer {name!r} exists: {trailer_file(name).parent}")
    if not dest.is_dir():
        raise TwinConfigError(f"--dir {dest}: not a folder")
    if (dest / name).exists():
        raise TwinConfigError(f"{dest / name} exists")
    if not os.access(dest, os.W_OK):
        raise TwinConfigError(f"{dest}: not writable")
    return dest / name


def adapted_mjcf(text: str, name: str, like: str) -> str:
    """The template's MJCF for ``name``: model name and mentions of the template replaced, a header saying
    where it came from (the template's own header described the template)."""
    header = (
        f"<!--\n  {name}: made by python -m twin new-trailer from the {like} MJCF (the template). Change the\n"
        "  numbers to your trailer's (sources in README.md); keep the layout rules of docs/adding-a-trailer.md\n"
        "  (python -m twin check-trailer checks them). Body frames tow_bar and trailer: origin at the hitch\n"
        "  point (0.20 m above ground), x along the tow bar towards the vehicle, z up. SI units.\n-->\n"
    )
    # (no "--" in the header: XML comments may not hold it)
    body = re.sub(r"\A\s*<!--.*?-->\s*", "", text, count=1, flags=re.DOTALL)
    body = body.replace(f'model="{like}"', f'model="{name}"').replace(like, name)
    return header + body


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def readme(name: str, like: str) -> str:
    """The README template: every parameter of the compiled template with its value and a source slot."""
    m, ids = compile_model(TwinConfig(trailer=like, lidar=False))
    p = params_from_model(m, like, 0.1)
    rows: list[tuple[str, str, str]] = []  # parameter, value, where it is set

    def row(what: str, value: str, where: str) -> None:
        rows.append((what, value, where))

    row("`l_hr` hitch -> footprint centre", f"{_fmt(p.l_hr_m)} m", "site `centre` x")
    if p.l_axle_m is not None:
        row("`l_axle` hitch -> rigid axle", f"{_fmt(p.l_axle_m)} m", "site `axle` x")
    row("footprint length x width", f"{_fmt(p.trailer_length_m)} x {_fmt(p.trailer_width_m)} m", "geom `footprint`")
    row("hitch stop (`hitch_limit_rad`)", f"+-{_fmt(p.hitch_limit_rad)} rad", "joint `hitch_yaw` range")
    for j in ("bar_pitch", "hitch_pitch", "hitch_roll"):
        lo, hi = m.jnt_range[m.joint(tn.TRAILER + j).id]
        row(f"joint `{j}` range", f"{_fmt(lo)} .. {_fmt(hi)} rad", f"joint `{j}`")
    row("empty mass (all bodies)", f"{_fmt(p.trailer_mass_kg)} kg", "the bodies below")
    for b in ids.trailer_bodies:
        mass = float(m.body_mass[b])
        if mass >= 0.01:  # tread bodies (1 g) hold joints only
            bname = m.body(b).name.removeprefix(tn.TRAILER)
            row(f"body `{bname}` mass", f"{_fmt(mass)} kg", f"body `{bname}` inertial")
    w = ids.trailer_wheels
    ty = castor_tyres(m, w.tyre_geoms, w.spin_dofs)
    trail = {int(ty.wheel_index[k]): float(ty.trail_m[k]) for k in range(len(ty.wheel_index))}
    stiff = {int(ty.wheel_index[k]): float(ty.lateral_stiffness_n_m[k]) for k in range(len(ty.wheel_index))}
    for k, (g, sw) in enumerate(zip(w.tyre_geoms, w.swivel_dofs, strict=True)):
        gname = m.geom(g).name.removeprefix(tn.TRAILER)
        kind = "castor" if sw >= 0 else "rigid wheel"
        row(f"{kind} `{gname}` radius", f"{_fmt(w.radii_m[k])} m", f"geom `{gname}` size")
        xyz = m.body_pos[int(m.geom_bodyid[g])] if sw < 0 else m.body_pos[int(m.jnt_bodyid[m.dof_jntid[sw]])]
        where = "wheel body pos" if sw < 0 else "castor body pos (the swivel axis)"
        row(f"{kind} `{gname}` x, y from the hitch", f"{_fmt(xyz[0])}, {_fmt(xyz[1])} m", where)
        spin = int(w.spin_dofs[k])
        row(f"{kind} `{gname}` spin armature", f"{_fmt(m.dof_armature[spin])} kg m^2", "wheel joint armature")
        if sw >= 0:
            row(f"castor `{gname}` swivel damping", f"{_fmt(m.dof_damping[sw])} N m s/rad", "swivel joint damping")
        if k in trail:
            row(f"castor `{gname}` trail e", f"{_fmt(trail[k])} m", "tread body pos")
            row(f"castor `{gname}` lateral stiffness C_Fy", f"{_fmt(stiff[k])} N/m", "tyre_lateral joint stiffness")
    for gid in ids.trailer_ground_geoms:
        gname = m.geom(gid).name.removeprefix(tn.TRAILER)
        if gid not in w.tyre_geoms:
            row(f"foot / skid `{gname}`", f"size {' '.join(_fmt(v) for v in m.geom_size[gid])} m", f"geom `{gname}`")
    for el in ET.parse(trailer_file(like)).getroot().iter("numeric"):
        row(f"`{el.get('name')}`", str(el.get("data")), "`<numeric>`")
    loads = static_loads_n(m, ids)
    load_text = ", ".join(f"{k} {v:.1f}" for k, v in loads.items())
    table = "\n".join(f"| {a} | {b} | {c} | {SOURCE_SLOT} |" for a, b, c in rows)
    centre = np.round(m.site(tn.TRAILER_CENTRE_SITE).pos, 3)
    return f"""# {name} — TODO: what it is, in a few words

`{name}.xml`, SI units, made by `python -m twin new-trailer {name} --like {like}` from the {like} MJCF.
Body `trailer`: origin **at the hitch point** (0.20 m above ground), x along the tow bar towards the
vehicle; the layout follows the rules of `docs/adding-a-trailer.md` (`python -m twin check-trailer {name}`
checks them). Change the numbers in `{name}.xml` to your trailer's and give a source for each: a data sheet,
a measurement, or "assumption" with the reasoning.

The values below are the template's as generated (site `centre` at {centre.tolist()} m); after editing,
`python -m twin info --trailer {name}` prints the compiled ones. Replace each `{SOURCE_SLOT}`.

| parameter | value | set in `{name}.xml` | source |
| --- | --- | --- | --- |
{table}

Static loads at rest, empty (N, settled in the twin; `python -m twin info --trailer {name}`): {load_text}.
"""


def new_trailer(name: str, like: str = DEFAULT_TEMPLATE, dest: Path | None = None) -> Path:
    """Write ``dest/NAME/`` (NAME.xml, README.md) whole; return the folder. TwinConfigError (one line) on bad
    input, with nothing written."""
    dest = tn.ASSETS_DIR if dest is None else Path(dest)
    final = check_new_name(name, like, dest)
    text = adapted_mjcf(trailer_file(like).read_text(encoding="utf-8"), name, like)
    try:
        ET.fromstring(text)
    except ET.ParseError as exc:
        raise TwinConfigError(f"the MJCF made from {like} does not parse ({exc}); nothing written") from None
    notes = readme(name, like)
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}.", dir=dest))  # hidden: twin.trailers does not see it
    try:
        (tmp / f"{name}.xml").write_text(text, encoding="utf-8")
        (tmp / "README.md").write_text(notes, encoding="utf-8")
        for f in tmp.iterdir():
            f.chmod(0o644)
        tmp.chmod(0o755)
        os.rename(tmp, final)  # fails if the folder appeared meanwhile: nothing replaced
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise TwinConfigError(f"{final}: {exc.strerror or exc}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


def found_by_default(folder: Path) -> bool:
    """The new folder is where every command looks (the assets or ``$TRAILER_TWIN_TRAILERS``)."""
    return any(folder.parent.resolve() == d.resolve() for d in search_dirs() if d.is_dir())


def hint_env(folder: Path) -> str:
    return f"export {ENV}={folder.parent}"
