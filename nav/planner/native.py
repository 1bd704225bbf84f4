"""The compiled search core of the hybrid A* (nav/planner/search_core.c), built with the system C
compiler on first use, cached like the MPC's generated code (ttutil.cbuild: ``$TRAILER_TWIN_CACHE``
or ``~/.cache/trailer-twin``, then ``planner/<key>/``) and called through ctypes.

``TRAILER_TWIN_PLANNER`` chooses the search: ``auto`` (default: the compiled core, the Python
search where it cannot be built or loaded, after one line on stderr), ``c`` (the compiled core or
an error) or ``python`` (the pure-Python search, the test oracle: the same paths, slower).
``HybridAStar.core`` overrides it per planner (the benchmark's in-run baseline).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import threading
from importlib import resources
from pathlib import Path

import numpy as np

from ttutil.cbuild import build_shared_library, compiled_available, requested_choice

ENV = "TRAILER_TWIN_PLANNER"
FLAGS = ("-O2", "-fPIC", "-shared", "-std=c11", "-D_POSIX_C_SOURCE=200809L", "-ffp-contract=off", "-fno-fast-math")
VERSION = "2"  # bump when the recipe below changes

# the parameter slots of tt_search, by name; the C file gets them as enums D_*, I_*, A_*
DOUBLES = [
    "x0",
    "y0",
    "inv_res",
    "ox",
    "oy",
    "cell_m",
    "gx",
    "gy",
    "gyaw",
    "goal_tol",
    "goal_yaw_tol",
    "shot_always",
    "dubins_within",
    "step_m",
    "heuristic_weight",
    "safety_margin",
    "reverse_margin",
    "start_margin",
    "r_vehicle",
    "r_trailer",
    "clear_w",
    "clear_pref",
    "yaw_res",
    "r_shot",
    "r_heur",
    "theta_max",
    "theta_rev",
    "path_spacing",
    "l_fh",
    "l_hr",
    "l_pivot",
    "dtheta",
    "deadline",
    "mv_vf",
    "mv_vr",
    "mv_cusp",
    "mv_horizon",
    "mv_r0",
    "mv_rate",
    "hitch_res",
]
INTS = [
    "nx",
    "ny",
    "ncx",
    "ncy",
    "n_keys",
    "yaw_bins",
    "hitch_bins",
    "n_prim",
    "n_samp",
    "n_vc",
    "n_tc",
    "n_theta",
    "max_expansions",
    "shot_every",
    "start_relax_depth",
    "trailer_aware",
    "prim_rev",
    "max_nodes",
    "scratch",
    "n_movers",
]
ARRAYS = [
    "padded",
    "h2d",
    "dx",
    "dy",
    "dyaw",
    "vx",
    "vy",
    "hx",
    "hy",
    "t_off",
    "t_off_raw",
    "v_off",
    "signs",
    "base_cost",
    "change_cost",
    "theta_table",
    "px",
    "py",
    "pyaw",
    "pz",
    "pg",
    "parent",
    "pk",
    "depth",
    "closed",
    "best_g",
    "heap_f",
    "heap_i",
    "scratch",
    "pt",
    "node_sign",
    "s_samp",
    "movers",
]

# tt_search statuses
FOUND_STRAIGHT, FOUND_SHOT = 1, 2
BUDGET, TIME, EXHAUSTED, KEY_RANGE, NODES_FULL = -1, -2, -3, -4, -5

_STATE: dict = {"lib": None, "error": None, "warned": False}
_LOCK = threading.Lock()  # a planner thread and the loop may ask for the core at the same time


def requested() -> str:
    """The core ``TRAILER_TWIN_PLANNER`` asks for (``auto`` when unset); a bad value is an error."""
    return requested_choice(ENV)


def source_text() -> str:
    enums = []
    for prefix, names in (("D", DOUBLES), ("I", INTS), ("A", ARRAYS)):
        enums.append("enum { " + ", ".join(f"{prefix}_{n}" for n in names) + f", {prefix}_COUNT }};")
    body = resources.files("nav.planner").joinpath("search_core.c").read_text()
    return "\n".join(enums) + "\n" + body


def _key(src: str) -> str:
    h = hashlib.sha256()
    for part in (VERSION, src, " ".join(FLAGS), os.environ.get("CC", "gcc")):
        h.update(part.encode())
    return h.hexdigest()[:20]


def load() -> ctypes.CDLL:
    """The compiled core (built on a cache miss); raises ``BuildError`` / ``OSError`` (one line)."""
    with _LOCK:
        return _load_locked()


def _load_locked() -> ctypes.CDLL:
    if _STATE["lib"] is not None:
        return _STATE["lib"]
    src = source_text()

    def write(tmp: Path) -> list[Path]:
        f = tmp / "search_core.c"
        f.write_text(src)
        return [f]

    lib_path, _ = build_shared_library(
        "planner",
        _key(src),
        "search_core",
        write,
        FLAGS,
        what="planner search core",  # a build of well under a second: not announced
    )
    lib = ctypes.CDLL(str(lib_path))
    fn = lib.tt_search
    fn.restype = ctypes.c_int64
    fn.argtypes = [ctypes.c_void_p] * 4
    _STATE["lib"] = lib
    return lib


def available(core: str | None = None) -> bool:
    """Whether the search should run compiled: ``core`` (None: ``TRAILER_TWIN_PLANNER``) is ``c``
    (a build failure raises) or ``auto`` and the core builds and loads (else one line on stderr,
    once per process, and the Python search runs)."""
    want = requested() if core is None else core
    return compiled_available(
        _STATE,
        want,
        load,
        env=ENV,
        what="nav.planner: compiled search core",
        label="HybridAStar.core",
        fallback="the Python search (same paths, slower",
    )


def reset() -> None:
    """Forget the loaded core and any build error (tests)."""
    _STATE.update(lib=None, error=None, warned=False)


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


def run(doubles: dict, ints: dict, arrays: dict) -> tuple[int, int, int, int]:
    """Call tt_search; ``arrays`` are C-contiguous numpy arrays of the right dtypes (float64, int64,
    uint8). Returns ``(status, expansions, final node, nodes)``."""
    lib = load()
    D = np.array([float(doubles.get(n, 0.0)) for n in DOUBLES], dtype=np.float64)
    ints_ = np.array([int(ints[n]) for n in INTS], dtype=np.int64)
    ptrs = (ctypes.c_void_p * len(ARRAYS))()
    for j, n in enumerate(ARRAYS):
        a = arrays[n]
        if not a.flags.c_contiguous or a.dtype not in _DTYPES:  # a copy would lose what the core writes
            raise TypeError(f"nav.planner.native.run: array {n} must be C-contiguous float64/int64/uint8")
        ptrs[j] = _ptr(a)
    out = np.zeros(4, dtype=np.int64)
    lib.tt_search(_ptr(D), _ptr(ints_), ctypes.addressof(ptrs), _ptr(out))
    return int(out[0]), int(out[1]), int(out[2]), int(out[3])


_DTYPES = (np.dtype(np.float64), np.dtype(np.int64), np.dtype(np.uint8))
