"""Generate C for the OCP functions once, compile it with the system compiler and cache it on disk.

The cache key is a SHA-256 of everything the generated code depends on: the serialised CasADi
functions themselves (so the baked-in nominal MLP weights, the geometry read from SystemParams,
N, M, the circle counts and the mode are all covered) and the compiler flags. Run-time
parameters (references, obstacles, residual weights, s_e, sigma_w, cost weights) are inputs of
the generated functions and never change the key.

Folder: ``$TRAILER_TWIN_CACHE`` or ``~/.cache/trailer-twin``, then ``mpc/<key>/``. The shared
library is written under a temporary name and renamed, so an interrupted build never leaves a
library that looks whole.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import casadi as ca

from ttutil.cbuild import build_shared_library, cache_root

__all__ = ["cache_root", "compile_functions", "problem_key"]

CODEGEN_VERSION = "1"  # bump when the generation recipe below changes


def problem_key(functions: list[ca.Function], flags: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    h.update(CODEGEN_VERSION.encode())
    h.update(ca.__version__.encode())  # type: ignore[attr-defined]  # casadi's stubs omit __version__
    for f in functions:
        h.update(f.name().encode())
        h.update(f.serialize().encode())
    h.update(" ".join(flags).encode())
    return h.hexdigest()[:20]


# process-level memo: the same key is loaded once per process (tests build several MPCs)
_LOADED: dict[str, dict[str, ca.Function]] = {}
BUILD_COUNT = {"compiled": 0, "loaded_from_disk": 0}


def compile_functions(
    functions: list[ca.Function], flags: tuple[str, ...], name: str = "trailer_mpc", label: str = ""
) -> tuple[dict[str, ca.Function], str, Path]:
    """Return ``({name: external Function}, key, library path)``, compiling only on a cache miss.
    A compile says so on stderr when :mod:`ttutil.progress` is on (``nav run``): "compiling the MPC for
    ``label`` (once, cached in DIR)" with a spinner on a terminal, start and done lines otherwise."""
    key = problem_key(functions, flags)
    if key in _LOADED:
        return _LOADED[key], key, cache_root() / "mpc" / key / f"{name}.so"

    def write(tmp: Path) -> list[Path]:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for f in functions:
            cg.add(f)
        cg.generate(str(tmp) + os.sep)
        return [tmp / f"{name}.c"]

    where = cache_root() / "mpc"
    lib, compiled = build_shared_library(
        "mpc",
        key,
        name,
        write,
        flags,
        what="MPC code",
        waiting=f"compiling the MPC{' for ' + label if label else ''} (once, cached in {where})",
        done="MPC compiled",
    )
    BUILD_COUNT["compiled" if compiled else "loaded_from_disk"] += 1
    loaded = {f.name(): ca.external(f.name(), str(lib)) for f in functions}
    _LOADED[key] = loaded
    return loaded, key, lib
