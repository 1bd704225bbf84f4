"""``trailer-twin PART ARGS...``: run ``python -m <package>`` for PART with ARGS (see the package docstring);
``trailer-twin list trailers|terrains|scenarios|conditions``: what ships, one line each."""

from __future__ import annotations

import runpy
import sys

from twin.catalog import LISTS as TWIN_LISTS
from twin.catalog import Entry, format_entries

# subcommand -> package whose __main__ it runs, and what it does (for --help)
PARTS: dict[str, tuple[str, str]] = {
    "twin": ("twin", "the digital twin: info, view, list, serve, new-trailer, check-trailer, render"),
    "datagen": ("datagen", "generate datasets, import ROS 2 bags (import-mcap)"),
    "train": ("training", "train the nominal model; 'train eval' scores a model on a dataset"),
    "nav": ("nav", "run a scenario closed loop (run), replay a recorded run (replay)"),
    "experiments": ("experiments", "the paper's experiments -> reports/"),
    "bench": ("benchmarks", "the performance benchmarks -> bench.json"),
}
# `trailer-twin list WHAT`: what ships, one line each (twin.catalog; conditions: experiments.config)
LISTS: dict[str, str] = {
    "trailers": "the trailer models (name, rated payload, what it is)",
    "terrains": "the floors (flat, bumpy)",
    "scenarios": "the shipped scenarios (name, trailer and payload, description)",
    "conditions": "the generalization experiment's conditions (python -m experiments --conditions ...)",
}
ALIASES = {"training": "train", "benchmarks": "bench", "evaluate": "experiments"}


def _usage() -> str:
    rows = "\n".join(f"  {name:<12} {what}" for name, (_, what) in PARTS.items())
    lists = "\n".join(f"  list {name:<12} {what}" for name, what in LISTS.items())
    return (
        "usage: trailer-twin PART [ARGS...]   (trailer-twin PART --help for a part's options)\n"
        f"       trailer-twin list {'|'.join(LISTS)}\n\nparts:\n{rows}\n\nlists:\n{lists}\n"
    )


def _conditions() -> list[Entry]:
    # lazy: experiments.config imports the twin's config (and MuJoCo); the other lists need neither
    from experiments.config import CONDITIONS

    return [
        Entry(
            c.name,
            c.label + ("" if c.paper else " (not in the paper)"),
            "in training" if c.trained else "beyond training",
        )
        for c in CONDITIONS
    ]


def list_main(args: list[str]) -> int:
    """``trailer-twin list WHAT``: one line per item on stdout."""
    if len(args) != 1 or args[0] in ("-h", "--help"):
        if args and args[0] in ("-h", "--help"):
            print(f"usage: trailer-twin list {{{','.join(LISTS)}}}")
            for name, what in LISTS.items():
                print(f"  {name:<12} {what}")
            return 0
        print(f"trailer-twin list: say what to list: one of {', '.join(LISTS)}", file=sys.stderr)
        return 2
    what = args[0]
    if what not in LISTS:
        print(f"trailer-twin list: unknown list {what!r} (one of: {', '.join(LISTS)})", file=sys.stderr)
        return 2
    entries = _conditions() if what == "conditions" else TWIN_LISTS[what]()
    print(format_entries(entries), end="")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(_usage(), end="")
        return 0 if args else 2
    if args[0] == "list":
        return list_main(args[1:])
    part = ALIASES.get(args[0], args[0])
    if part not in PARTS:
        print(f"trailer-twin: unknown part {args[0]!r} (one of: {', '.join(PARTS)}, list)", file=sys.stderr)
        return 2
    package = PARTS[part][0]
    saved = sys.argv
    sys.argv = [f"trailer-twin {part}", *args[1:]]
    try:
        runpy.run_module(package, run_name="__main__", alter_sys=True)
    except SystemExit as exc:  # every __main__ ends with sys.exit(main())
        code = exc.code
        if code is None or isinstance(code, int):
            return code or 0
        print(code, file=sys.stderr)  # sys.exit("message"): print it as the interpreter would
        return 1
    finally:
        sys.argv = saved
    return 0
