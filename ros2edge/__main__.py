"""``python -m ros2edge serve SCENARIO.toml [...]`` (the same as ``python -m twin serve``) and
``python -m ros2edge bench [N]`` (the DDS benchmark: N round trips, default 300, as JSON)."""

from __future__ import annotations

import json
import sys

USAGE = "usage: python -m ros2edge {serve SCENARIO.toml [...] | bench [N]}"


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    cmd, rest = (argv[0], argv[1:]) if argv else ("", [])
    if cmd == "serve":
        from ros2edge.serve import main as serve_main  # lazy: each subcommand loads only its own stack

        return serve_main(rest)
    if cmd == "bench":
        if len(rest) > 1 or (rest and not rest[0].isdigit()):
            print(f"ros2edge bench: expected at most one count of round trips, got {' '.join(rest)!r}", file=sys.stderr)
            return 2
        from ros2edge.bench import run_dds_bench  # lazy: the closed loop loads the whole stack

        print(json.dumps(run_dds_bench(n_roundtrips=int(rest[0]) if rest else 300), indent=2))
        return 0
    if cmd in ("-h", "--help"):
        print(USAGE)
        return 0
    print(f"ros2edge: {f'unknown command {cmd!r}; ' if cmd else ''}{USAGE}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
