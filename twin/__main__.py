"""``python -m twin info --trailer NAME [--payload KG]``, ``python -m twin view --trailer NAME``,
``python -m twin list trailers|terrains|scenarios`` (:mod:`twin.catalog`),
``python -m twin new-trailer NAME --like TEMPLATE`` (:mod:`twin.newtrailer`),
``python -m twin check-trailer NAME`` (:mod:`twin.trailercheck`), ``python -m twin render NAME --out FILE.png``
(:mod:`twin.render`) and ``python -m twin serve SCENARIO.toml [--report FILE] [--rtf X]`` (:mod:`ros2edge.serve`,
found by its entry point ``twin.serve`` in ``trailer_twin.commands``: the twin does not import the ROS 2 edge)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import NoReturn

from ttutil.helpfmt import DefaultsHelpFormatter
from ttutil.plugins import COMMANDS, PluginUnavailable, load
from twin import TERRAINS, TRAILERS
from twin.catalog import LISTS, format_entries
from twin.errors import TwinConfigError

# The commands that import MuJoCo (about 1 s) or build on it live in twin.commands, imported once a
# command needs it, so `list`, `--help` and the one-line errors stay quick.


class _OneLineParser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs) -> None:  # --help shows every default (ttutil.helpfmt)
        kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:  # one line, not argparse's usage block
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _parser() -> argparse.ArgumentParser:
    p = _OneLineParser(prog="python -m twin", description="MuJoCo digital twin of a HUNTER SE towing a trailer")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_OneLineParser)
    info = sub.add_parser("info", help="print the composed system's parameters as JSON")
    info.add_argument("--trailer", required=True, help=f"one of: {', '.join(TRAILERS)}")
    info.add_argument(
        "--payload",
        type=float,
        default=0.0,
        help="payload (barbell plates) in kg, 0 .. the trailer's rating (default 0)",
    )
    info.add_argument(
        "--payload-position",
        type=_triple,
        default=(0.0, 0.0, 0.0),
        metavar="X,Y,Z",
        help="plate stack on the deck: x, y (m) from the trailer's payload mount (x towards the hitch, "
        "y left) and z (m) of its base above the mount; default 0,0,0",
    )
    view = sub.add_parser("view", help="open MuJoCo's interactive viewer (needs a display)")
    view.add_argument("--trailer", required=True, help=f"one of: {', '.join(TRAILERS)}")
    view.add_argument("--payload", type=float, default=0.0, help="payload in kg (default 0)")
    view.add_argument("--terrain", default="flat", choices=TERRAINS, help="floor (default flat)")
    sub.add_parser("serve", help="the scenario's twin as a ROS 2 robot over DDS (ros2edge.serve)", add_help=False)
    lst = sub.add_parser("list", help="the trailers, terrains or shipped scenarios, one line each")
    lst.add_argument("what", choices=("trailers", "terrains", "scenarios"), help="what to list")
    new = sub.add_parser(
        "new-trailer", help="a new trailer folder from a template: NAME.xml and a README with every parameter"
    )
    new.add_argument("name", metavar="NAME", help="the new trailer's name: lower-case letters, digits, _")
    new.add_argument("--like", default="luggage_cart", help=f"template trailer, one of: {', '.join(TRAILERS)}")
    new.add_argument(
        "--dir",
        type=Path,
        default=None,
        help="write DIR/NAME/ instead of into the twin's assets (then export TRAILER_TWIN_TRAILERS=DIR); "
        "default: the assets folder (assets/mjcf in a checkout)",
    )
    chk = sub.add_parser(
        "check-trailer", help="static loads, hitch stop, geometry, a short drive and the closed-loop smoke course"
    )
    chk.add_argument("name", metavar="NAME", help=f"trailer, one of: {', '.join(TRAILERS)}")
    chk.add_argument(
        "--payload",
        type=float,
        default=None,
        metavar="KG",
        help="payload of the load and drive checks (default: rated)",
    )
    chk.add_argument(
        "--out", type=Path, default=None, help="folder of the closed-loop run (default runs/check-trailer/NAME)"
    )
    chk.add_argument("--no-course", action="store_true", help="skip the closed-loop course (the verdict says so)")
    chk.add_argument("--quiet", action="store_true", help="no progress lines on stderr, only the verdict")
    ren = sub.add_parser("render", help="a lit PNG of the vehicle towing the trailer, headless (EGL or OSMesa)")
    ren.add_argument("name", metavar="NAME", help=f"trailer, one of: {', '.join(TRAILERS)}")
    ren.add_argument("--out", type=Path, required=True, help="the PNG to write")
    ren.add_argument("--payload", type=float, default=0.0, metavar="KG", help="payload (plates) in kg (default 0)")
    ren.add_argument("--size", type=_size, default=(1280, 720), metavar="WxH", help="picture size (default 1280x720)")
    return p


def _size(text: str) -> tuple[int, int]:
    w, sep, h = text.lower().partition("x")
    if not (sep and w.isdigit() and h.isdigit() and 16 <= int(w) <= 4096 and 16 <= int(h) <= 4096):
        raise argparse.ArgumentTypeError(f"expected WxH in pixels (16 .. 4096 each), got {text!r}")
    return int(w), int(h)


def _triple(text: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z in metres, got {text!r}")
    return vals  # type: ignore[return-value]


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "serve":
        return serve(argv[1:])
    args = _parser().parse_args(argv)
    if args.cmd == "list":
        print(format_entries(LISTS[args.what]()), end="")
        return 0
    # lazy: MuJoCo and the model's builders (module note)
    from twin import commands

    try:
        if args.cmd == "info":
            print(json.dumps(commands.info(args.trailer, args.payload, args.payload_position), indent=2))
            return 0
        if args.cmd == "new-trailer":
            return commands.new_trailer(args.name, args.like, args.dir)
        if args.cmd == "check-trailer":
            return commands.check_trailer(args.name, args.payload, args.out, not args.no_course, args.quiet)
        if args.cmd == "render":
            return commands.render(args.name, args.out, args.payload, args.size)
        return commands.view(args.trailer, args.payload, args.terrain)
    except TwinConfigError as e:
        print(f"twin {args.cmd}: {e}", file=sys.stderr)
        return 2


def serve(argv: list[str]) -> int:
    """``twin serve``: the entry point ``twin.serve`` (``ros2edge.serve:main``), one line if it is missing."""
    try:
        serve_main = load(COMMANDS, "twin.serve", "the ROS 2 edge (package ros2edge)")
    except PluginUnavailable as exc:
        print(f"twin serve: {exc}", file=sys.stderr)
        return 2
    return int(serve_main(argv))


if __name__ == "__main__":
    sys.exit(main())
