"""The MPC's compiled glue: condensing of the SQP subproblem in C (nav/mpc/condense.c), built with the
system C compiler on first use, cached like the generated OCP code (ttutil.cbuild:
``$TRAILER_TWIN_CACHE`` or ``~/.cache/trailer-twin``, then ``mpc_glue/<key>/``), called through ctypes
with pointers to buffers that are allocated once per MPC.

``TRAILER_TWIN_MPC`` chooses the glue: ``auto`` (default: the compiled glue, the numpy path where it
cannot be built or loaded, after one line on stderr), ``c`` (the compiled glue or an error) or
``python`` (the numpy path, the test oracle: the same solutions within solver tolerance, slower).
``MPC(..., glue=...)`` overrides it per MPC (the benchmark's in-run baseline).
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import threading
from importlib import resources
from pathlib import Path

import numpy as np

from ttutil.cbuild import build_shared_library, compiled_available, requested_choice

ENV = "TRAILER_TWIN_MPC"
FLAGS = ("-O3", "-fPIC", "-shared", "-std=c11")
VERSION = "1"  # bump when the recipe below changes
DAQP_INF = 1e30  # DAQP treats |bound| >= 1e30 as infinite (condense.c clamps to it)

# slot order of condense.c's enums (I_*, D_*, P_*)
_INTS = ("nx", "nu", "N", "ncs", "nct", "nh", "nhc", "nhtc", "n_keep", "obs0", "n_obs", "row_hitch", "row_yaw")
_DOUBLES = ("levenberg", "hitch_max", "yaw_max", "yaw_max0", "has_fix")
_LIN_OUTS = ("A", "B", "Hs", "gs", "hs", "Jhs", "Ht", "gt", "ht", "Jht")  # names of the compiled lin outputs
_INPUTS = ("U", "u_prev", "rate", "lb", "ub", "fix")
_WORK = ("S", "work")
_OUTPUTS = ("H", "g", "A_qp", "bu", "bl", "hitch_val", "yaw_val", "obs_val")

_STATE: dict = {"lib": None, "error": None, "warned": False}
_LOCK = threading.Lock()


def requested() -> str:
    """The glue ``TRAILER_TWIN_MPC`` asks for (``auto`` when unset); a bad value is an error."""
    return requested_choice(ENV)


def _source() -> str:
    return resources.files("nav.mpc").joinpath("condense.c").read_text()


def _key(src: str) -> str:
    h = hashlib.sha256()
    for part in (VERSION, src, " ".join(FLAGS), os.environ.get("CC", "gcc")):
        h.update(part.encode())
    return h.hexdigest()[:20]


def load() -> ctypes.CDLL:
    """The compiled glue (built on a cache miss); raises ``BuildError`` / ``OSError`` (one line)."""
    with _LOCK:
        if _STATE["lib"] is not None:
            return _STATE["lib"]
        src = _source()

        def write(tmp: Path) -> list[Path]:
            f = tmp / "condense.c"
            f.write_text(src)
            return [f]

        # a build of well under a second: not announced
        lib_path, _ = build_shared_library("mpc_glue", _key(src), "condense", write, FLAGS, what="MPC glue")
        lib = ctypes.CDLL(str(lib_path))
        fn = lib.tt_mpc_condense
        fn.restype = ctypes.c_int64
        fn.argtypes = [ctypes.c_void_p] * 3
        _STATE["lib"] = lib
        return lib


def available(glue: str | None = None) -> bool:
    """Whether the MPC should run the compiled glue: ``glue`` (None: ``TRAILER_TWIN_MPC``) is ``c``
    (a build failure raises) or ``auto`` and the glue builds and loads (else one line on stderr, once
    per process, and the numpy path runs)."""
    want = requested() if glue is None else glue
    return compiled_available(
        _STATE,
        want,
        load,
        env=ENV,
        what="nav.mpc: compiled glue",
        label="MPC glue",
        fallback="the numpy path (same solutions, slower",
    )


def reset() -> None:
    """Forget the loaded glue and any build error (tests)."""
    _STATE.update(lib=None, error=None, warned=False)


class NativeCondenser:
    """Condensing into preallocated buffers with one C call; ``lin_outs`` / ``U`` are the compiled
    linearisation's output buffers and its U input buffer (read in place, never copied)."""

    def __init__(self, cond, lin_outs: dict[str, np.ndarray], U: np.ndarray, yaw_max: float) -> None:
        fn = load().tt_mpc_condense
        nx, nu, N, nU = cond.nx, cond.nu, cond.N, cond.nU
        self.nU, self.N, self.n_keep, self.m = nU, N, cond.n_keep, cond.m_hard
        ncs, nct, nhtc = len(cond.idx_cs), len(cond.idx_ct), len(cond.idx_ht)
        nh = lin_outs["hs"].size // N
        nhc = lin_outs["Jhs"].size // (N * nh)
        dims = dict(
            nx=nx,
            nu=nu,
            N=N,
            ncs=ncs,
            nct=nct,
            nh=nh,
            nhc=nhc,
            nhtc=nhtc,
            n_keep=cond.n_keep,
            obs0=cond.rows_obs.start,
            n_obs=cond.n_obs_total if cond.n_keep > 0 else 0,
            row_hitch=cond.row_hitch,
            row_yaw=cond.row_yaw,
        )
        idx = [cond.idx_cs, cond.idx_ct, cond.idx_ht, cond.hs_state_cols, cond.hs_input_cols]
        self.iv = np.concatenate([np.array([dims[k] for k in _INTS])] + [np.asarray(a) for a in idx]).astype(np.int64)
        self.dv = np.zeros(len(_DOUBLES))
        self.dv[_DOUBLES.index("levenberg")] = cond.levenberg
        self.dv[_DOUBLES.index("yaw_max")] = yaw_max
        self.inputs = {
            "u_prev": np.zeros(nu),
            "rate": np.zeros(nu),
            "lb": np.zeros(nU),
            "ub": np.zeros(nU),
            "fix": np.zeros(nu),
        }
        m = cond.m_hard
        self.out = {
            "S": np.zeros((N + 1) * nx * nU),
            "work": np.zeros(2 * max(ncs, nct) * nU),
            "H": np.zeros((nU, nU)),
            "g": np.zeros(nU),
            "A_qp": np.zeros((m, nU)),
            "bu": np.zeros(nU + m),
            "bl": np.zeros(nU + m),
            "hitch_val": np.zeros(N),
            "yaw_val": np.zeros(N),
            "obs_val": np.zeros(N * cond.n_keep),
        }
        arrays = {**lin_outs, "U": U, **self.inputs, **self.out}
        self._keep = arrays  # the pointers below stay valid while these arrays live
        for a in arrays.values():
            if a.dtype != np.float64 or not a.flags.c_contiguous:
                raise ValueError("NativeCondenser: buffers must be contiguous float64")
        order = _LIN_OUTS + _INPUTS + _WORK + _OUTPUTS
        self.ptrs = (ctypes.c_void_p * len(order))(*(arrays[k].ctypes.data for k in order))
        self._fn = fn
        self._args = (self.iv.ctypes.data, self.dv.ctypes.data, ctypes.addressof(self.ptrs))

    def set_bounds(self, u_prev, rate, U_lb, U_ub, hitch_max: float, yaw_max0: float | None, fix_u0) -> None:
        """Per-solve bounds (as Condenser.build's arguments; U_lb / U_ub (nu, N))."""
        inp, dv = self.inputs, self.dv
        inp["u_prev"][:] = u_prev
        inp["rate"][:] = rate
        inp["lb"][:] = np.asarray(U_lb, dtype=float).reshape(-1, order="F")
        inp["ub"][:] = np.asarray(U_ub, dtype=float).reshape(-1, order="F")
        dv[1] = hitch_max
        dv[3] = math.nan if yaw_max0 is None else yaw_max0
        dv[4] = 0.0 if fix_u0 is None else 1.0
        if fix_u0 is not None:
            inp["fix"][:] = fix_u0

    def condense(self) -> dict:
        """One C call; the hard QP and the values the soft QP needs, as views of the buffers."""
        rc = self._fn(*self._args)
        if rc != 0:
            raise RuntimeError(f"nav.mpc: compiled condensing refused its dimensions (code {rc})")
        o, nU, N = self.out, self.nU, self.N
        A, bu, bl = o["A_qp"], o["bu"], o["bl"]
        r1, r2 = nU + N, nU + 2 * N
        return dict(
            H=o["H"],
            g=o["g"],
            qp_hard=(A, bu, bl),  # DAQP layout: nU simple bounds, then the rows
            rate_rows=A[:nU],
            rate_lo=bl[nU : 2 * nU],
            rate_hi=bu[nU : 2 * nU],
            hitch_rows=A[nU:r1],
            hitch_lo=bl[2 * nU : nU + r1],
            hitch_hi=bu[2 * nU : nU + r1],
            yaw_rows=A[r1:r2],
            yaw_lo=bl[nU + r1 : nU + r2],
            yaw_hi=bu[nU + r1 : nU + r2],
            obs_rows=A[r2:],
            obs_lo=bl[nU + r2 :],
            lbx=bl[:nU],
            ubx=bu[:nU],
            obs_val=o["obs_val"].reshape(N, self.n_keep),
            hitch_val=o["hitch_val"],
            yaw_val=o["yaw_val"],
        )
