"""The ``python -m twin`` commands that compile or run the model: ``info``, ``view``, ``new-trailer``,
``check-trailer``, ``render``. :mod:`twin.__main__` imports this module (and with it MuJoCo, about
1 s) only once a command needs it, so ``list``, ``--help`` and the usage errors stay quick."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from twin import TRAILERS
from twin import names as tn
from twin.compose import compile_model, static_loads_n
from twin.config import TwinConfig
from twin.errors import TwinConfigError
from twin.newtrailer import found_by_default, hint_env
from twin.newtrailer import new_trailer as write
from twin.params import params_from_model
from twin.render import render_png
from twin.sim import Twin
from twin.trailercheck import check_trailer as run
from twin.trailercheck import verdict
from twin.trailers import not_a_trailer


def info(trailer: str, payload_kg: float, payload_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> dict:
    """SystemParams as a dict, plus the payload position and ``static_loads_n`` (each trailer wheel/foot
    and "hitch", N, at rest on a flat floor)."""
    cfg = TwinConfig(trailer=trailer, payload_kg=float(payload_kg), payload_position_m=payload_position_m, lidar=False)
    m, ids = compile_model(cfg)
    out = params_from_model(m, trailer, cfg.control_dt_s).to_dict()
    out["payload_position_m"] = list(cfg.payload_position_m)
    out["rated_payload_kg"] = tn.numeric(m, tn.TRAILER + tn.RATED_PAYLOAD)
    out["static_loads_n"] = static_loads_n(m, ids)
    return out


def view(trailer: str, payload_kg: float, terrain: str) -> int:
    cfg = TwinConfig(trailer=trailer, payload_kg=payload_kg, terrain=terrain, lidar=False)  # validates first
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) and sys.platform.startswith("linux"):
        print(
            "twin view: no display (DISPLAY/WAYLAND_DISPLAY unset); the viewer needs one. "
            "Use 'python -m twin info' headless.",
            file=sys.stderr,
        )
        return 2
    import mujoco.viewer  # lazy: the viewer loads GLFW, only once a display is known

    tw = Twin(cfg)
    mujoco.viewer.launch(tw.model, tw.data)
    return 0


def _known(name: str) -> None:
    if name not in TRAILERS:
        why = not_a_trailer(name)  # a folder of that name that does not parse as a trailer says why
        raise TwinConfigError(why or f"unknown trailer {name!r} (one of: {', '.join(TRAILERS)})")


def new_trailer(name: str, like: str, dest: Path | None) -> int:
    folder = write(name, like, dest)
    print(f"twin new-trailer: wrote {folder}/ ({name}.xml from {like}, README.md with the parameters to source)")
    if not found_by_default(folder):
        print(f"twin new-trailer: the commands find it after: {hint_env(folder)}")
    print(f"twin new-trailer: next: edit {folder / (name + '.xml')}, then python -m twin check-trailer {name}")
    return 0


def check_trailer(name: str, payload_kg: float | None, out: Path | None, course: bool, quiet: bool) -> int:
    _known(name)
    if payload_kg is not None:
        TwinConfig(trailer=name, payload_kg=payload_kg, lidar=False)  # the rating and bounds, one line
    ok, line = verdict(name, run(name, payload_kg=payload_kg, out_dir=out, course=course, quiet=quiet))
    print(line)
    return 0 if ok else 1


def render(name: str, out: Path, payload_kg: float, size: tuple[int, int]) -> int:
    _known(name)
    path = render_png(name, out, payload_kg=payload_kg, width=size[0], height=size[1])
    print(f"twin render: wrote {path} ({size[0]}x{size[1]})")
    return 0
