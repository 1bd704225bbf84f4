"""Compile C sources into a shared library once and cache it on disk (the MPC's generated code,
nav.mpc.codegen; the planner's search core, nav.planner.native).

Folder: ``$TRAILER_TWIN_CACHE`` or ``~/.cache/trailer-twin``, then ``KIND/KEY/`` (a read-only home:
the same under the temporary folder). The library is written under a temporary name and renamed,
so an interrupted build never leaves a library that looks whole. The caller chooses the key: it
must cover everything the library depends on (sources and flags).
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from ttutil.progress import Waiting

__all__ = ["BuildError", "build_shared_library", "cache_root"]


class BuildError(RuntimeError):
    """The compiler is missing or failed; the message is one line."""


def cache_root() -> Path:
    root = os.environ.get("TRAILER_TWIN_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "trailer-twin"


def library_path(kind: str, key: str, name: str) -> Path:
    """Where ``build_shared_library`` keeps that library (it may not exist yet)."""
    folder = cache_root() / kind / key
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:  # read-only home (some CI sandboxes): build under the temp folder instead
        folder = Path(tempfile.gettempdir()) / "trailer-twin" / kind / key
        folder.mkdir(parents=True, exist_ok=True)
    return folder / f"{name}.so"


def build_shared_library(
    kind: str,
    key: str,
    name: str,
    write_sources: Callable[[Path], list[Path]],
    flags: tuple[str, ...],
    *,
    what: str,
    waiting: str | None = None,
    done: str = "done",
) -> tuple[Path, bool]:
    """``(library path, compiled now)``. On a cache miss ``write_sources(tmp)`` writes the C files
    into a temporary folder and returns their paths; they are compiled with ``$CC`` (default gcc),
    ``flags`` and ``-lm``. ``what`` names the code in the error ("MPC code"); ``waiting`` / ``done``
    are the progress lines (:class:`ttutil.progress.Waiting`; None: a build too short to announce).
    Raises :class:`BuildError` (one line)."""
    lib = library_path(kind, key, name)
    if lib.exists():
        return lib, False
    folder = lib.parent
    announce = Waiting(waiting, prefix="nav: ", done=done) if waiting else contextlib.nullcontext()
    with announce, tempfile.TemporaryDirectory(dir=folder) as tmp:
        srcs = write_sources(Path(tmp))
        out_tmp = Path(tmp) / f"{name}.so"
        cc = os.environ.get("CC", "gcc")
        cmd = [cc, *flags, *(str(s) for s in srcs), "-o", str(out_tmp), "-lm"]
        try:
            res = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as exc:  # no compiler on PATH
            raise BuildError(f"{what} compilation failed ({cc}): {exc.strerror or exc}") from None
        if res.returncode != 0:
            lines = res.stderr.strip().splitlines() or ["no compiler output"]
            first_error = next((ln.strip() for ln in lines if "error" in ln), lines[-1].strip())
            raise BuildError(f"{what} compilation failed ({cc}): {first_error}")
        os.replace(out_tmp, lib)
    return lib, True


CHOICES = ("auto", "c", "python")  # what an environment switch of a compiled part may ask for


def requested_choice(env: str) -> str:
    """The choice ``$env`` asks for (``auto`` when unset); a bad value is an error naming the variable."""
    v = os.environ.get(env, "auto").strip().lower() or "auto"
    if v not in CHOICES:
        raise ValueError(f"{env} must be one of {', '.join(CHOICES)}, got {v!r}")
    return v


def compiled_available(
    state: dict, want: str, load: Callable[[], object], *, env: str, what: str, label: str, fallback: str
) -> bool:
    """Whether to run a compiled part: ``want`` is ``c`` (a build failure raises ``RuntimeError``) or
    ``auto`` and ``load()`` builds and loads it (else one line on stderr, once per ``state``, and the
    pure-Python ``fallback`` runs); ``python`` never loads it. ``state`` holds ``error`` and ``warned``
    (the caller's module state, reset by its tests); ``label`` names the argument in a bad-value error."""
    if want not in CHOICES:
        raise ValueError(f"{label} must be one of {', '.join(CHOICES)} or None, got {want!r}")
    if want == "python":
        return False
    if state["error"] is None:
        try:
            load()
            return True
        except (BuildError, OSError, AttributeError) as exc:
            state["error"] = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if want == "c":
        raise RuntimeError(f"{what} unavailable: {state['error']}")
    if not state["warned"]:
        state["warned"] = True
        print(f"{what} unavailable ({state['error']}); using {fallback}; {env}=python silences this)", file=sys.stderr)
    return False
