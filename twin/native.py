"""The twin's per-tick logic compiled (twin/substep.c): the low-level sub-steps of ``Twin.step`` (castor tyres'
tilt refresh, the low level, the limit sub-stepping, the physics steps) in one C call per control tick, and the
trailer tyres' contact loads with the friction they imply plus the drive tyres' slip in one more. Built with the
system C compiler against the mujoco wheel's headers and its ``libmujoco`` on first use, cached like the MPC's
glue (ttutil.cbuild: ``$TRAILER_TWIN_CACHE`` or ``~/.cache/trailer-twin``, then ``twin_substep/<key>/``), called
through ctypes on the raw ``mjModel`` / ``mjData`` pointers.

``TRAILER_TWIN_TWIN`` chooses: ``auto`` (default: the compiled part, the Python path where it cannot be built or
loaded, after one line on stderr), ``c`` (the compiled part or an error) or ``python`` (the Python path: the
test oracle, bit-identical rollouts, slower). ``Twin(cfg, compiled=...)`` overrides it per twin (the bench's
in-run baseline).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import threading
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

from ttutil.cbuild import build_shared_library, compiled_available, requested_choice

ENV = "TRAILER_TWIN_TWIN"
VERSION = "1"  # bump when the recipe below changes
_MJ_DIR = Path(mujoco.__file__).parent
_MJ_LIB = f"libmujoco.so.{mujoco.__version__}"


def _flags() -> tuple[str, ...]:
    d = str(_MJ_DIR)
    return (
        "-O2",
        "-fPIC",
        "-shared",
        "-std=c11",
        "-ffp-contract=off",  # no fused multiply-add: the Python oracle's roundings
        f"-I{d}/include",
        "-Wl,--no-as-needed",
        f"-L{d}",
        f"-l:{_MJ_LIB}",
        f"-Wl,-rpath,{d}",
    )


# slot order of substep.c's enums (I_*, D_*, S_*)
_INTS = (
    "sub",
    "fine",
    "hitch_q",
    "root_dof",
    "sa_l",
    "sa_r",
    "pa_l",
    "pa_r",
    "ia_l",
    "ia_r",
    "wd_l",
    "wd_r",
    "ntilt",
    "nwheel",
    "ncastor",
    "ntarget",
    "npair_t",
    "base_body",
)
_DOUBLES = (
    "l",
    "tf",
    "tr",
    "r",
    "step_rad",
    "step_v",
    "ki_dt",
    "i_max",
    "dt",
    "dt_fine",
    "fine_hitch",
    "fine_speed2",
    "v_sign",
    "c_rr",
    "ref",
    "exp_m1",
    "preload",
    "arm",
    "mu_p",
    "mu_lo",
    "mu_hi",
    "floor",
    "jack_limit",
)
_L_HEAD = 6  # substep.c's L_HEAD
N_LOW_STATE = 5  # delta_ref, v_ref, i_l, i_r, stopped; then the end of a tick's rim, body, slip, diverged
N_STATE = N_LOW_STATE + 4  # then the trailer tyres' loads

_STATE: dict = {"lib": None, "error": None, "warned": False}
_LOCK = threading.Lock()


def requested() -> str:
    """What ``TRAILER_TWIN_TWIN`` asks for (``auto`` when unset); a bad value is an error."""
    return requested_choice(ENV)


def _source() -> str:
    return resources.files("twin").joinpath("substep.c").read_text()


def _key(src: str) -> str:
    h = hashlib.sha256()
    for part in (VERSION, src, " ".join(_flags()), os.environ.get("CC", "gcc"), mujoco.__version__):
        h.update(part.encode())
    return h.hexdigest()[:20]


def load() -> ctypes.CDLL:
    """The compiled part (built on a cache miss); raises ``BuildError`` / ``OSError`` (one line)."""
    with _LOCK:
        if _STATE["lib"] is not None:
            return _STATE["lib"]
        src = _source()

        def write(tmp: Path) -> list[Path]:
            f = tmp / "substep.c"
            f.write_text(src)
            return [f]

        path, _ = build_shared_library("twin_substep", _key(src), "substep", write, _flags(), what="twin sub-steps")
        lib = ctypes.CDLL(str(path))
        vp, d = ctypes.c_void_p, ctypes.c_double
        lib.tt_twin_substeps.restype = ctypes.c_int
        lib.tt_twin_substeps.argtypes = [vp, vp, vp, vp, vp, vp, vp, vp, vp, ctypes.c_long, d, d, ctypes.c_long]
        lib.tt_twin_error.restype = ctypes.c_char_p
        lib.tt_twin_error.argtypes = []
        _STATE["lib"] = lib
        return lib


def available(compiled: str | None = None) -> bool:
    """Whether a twin should run the compiled part: ``compiled`` (None: ``TRAILER_TWIN_TWIN``) is ``c`` (a build
    failure raises) or ``auto`` and it builds and loads (else one line on stderr, once per process, and the
    Python path runs)."""
    want = requested() if compiled is None else compiled
    return compiled_available(
        _STATE,
        want,
        load,
        env=ENV,
        what="twin: compiled sub-steps",
        label="twin compiled",
        fallback="the Python path (same rollouts, slower",
    )


def reset() -> None:
    """Forget the loaded library and any build error (tests)."""
    _STATE.update(lib=None, error=None, warned=False)


class NativeSteps:
    """The arrays one twin's C calls read (``ints``, ``doubles``) and carry between calls (``state``), and the
    two calls. Built by ``Twin`` from its own objects (``twin.sim``); ``state`` holds the low level's
    references and integrals (``load_low`` / ``store_low`` move them to and from ``twin.lowlevel.LowLevel``) and
    the end of the last control tick's outputs and the trailer tyres' loads it read."""

    def __init__(
        self,
        m: mujoco.MjModel,
        d: mujoco.MjData,
        ints: dict,
        doubles: dict,
        int_tail: list,
        double_tail: list,
        feet: tuple[int, list[int], float, float] | None = None,
        geom_class: list[int] | None = None,
    ) -> None:
        """``feet``: the sliding feet the C sub-steps refresh (twin.slider: first actuator, the feet's geoms,
        stiction speed v_s, g dt), None: none (or the Python refresh runs). ``geom_class``: each geom's class for
        the contact latch (twin.collision: 1 vehicle, 2 trailer, 4 obstacle, 0 none)."""
        lib = load()
        self.ints = np.array([int(ints[k]) for k in _INTS] + [int(x) for x in int_tail], dtype=np.int64)
        self.doubles = np.array([float(doubles[k]) for k in _DOUBLES] + [float(x) for x in double_tail])
        self.nwheel = int(ints["nwheel"])
        self.state = np.zeros(N_STATE + self.nwheel)
        self._loads = self.state[N_STATE:]
        a0, geoms, v_s, g_dt = feet if feet is not None else (0, [], 0.0, 0.0)
        nf = len(geoms)
        self.feet = nf > 0
        self.slider_ints = np.array([nf, a0, *geoms], dtype=np.int64)
        self.slider_doubles = np.array([v_s, g_dt])
        self.slider_state = np.zeros(2 + 3 * nf)
        self._nf = nf
        cls = list(geom_class) if geom_class is not None else [0] * m.ngeom
        nc = sum(1 for c in cls if c)
        cap = max(1, nc * (nc - 1) // 2)  # every distinct pair of classified geoms
        self.latch = np.zeros(_L_HEAD + len(cls) + 2 * cap, dtype=np.int64)
        self.latch[:3] = (0, cap, len(cls))
        self.latch[_L_HEAD : _L_HEAD + len(cls)] = cls
        self._pairs0 = _L_HEAD + len(cls)
        self._keep = (m, d)  # the pointers below stay valid while these live
        head: tuple[int, ...] = (m._address, d._address, self.ints.ctypes.data, self.doubles.ctypes.data)
        head += (self.state.ctypes.data, self.slider_ints.ctypes.data, self.slider_doubles.ctypes.data)
        head += (self.slider_state.ctypes.data, self.latch.ctypes.data)
        self._substeps, self._error = lib.tt_twin_substeps, lib.tt_twin_error
        self._head = head
        self._floor = _DOUBLES.index("floor")

    def substeps(self, n: int, v: float, delta: float, latch=None, end: bool = False) -> None:
        """``n`` low-level ticks at the setpoint (v, delta); ``latch``: the CollisionMonitor whose latch runs after
        each tick's physics (its flags and pairs merged in here), None: no latch; ``end``: then the end of the
        control tick (kinematics, drive slip, tyre loads and friction: ``end_of_tick``)."""
        lat = self.latch
        if latch is None:
            lat[0] = 0
            if self._substeps(*self._head, n, v, delta, end):
                self._fatal()
            return
        lat[0] = 1
        lat[3:6] = 0
        if self._substeps(*self._head, n, v, delta, end):
            self._fatal()
        coll, self_coll, npair = lat[3:6].tolist()
        if coll:
            latch.collision = True
        if self_coll:
            latch.self_collision = True
        if npair:
            p = lat[self._pairs0 : self._pairs0 + 2 * npair].tolist()
            latch.pairs.update(zip(p[0::2], p[1::2], strict=True))

    def _fatal(self) -> None:
        """MuJoCo stopped inside the C call (mju_error): its message, as the bindings raise it."""
        raise mujoco.FatalError(self._error().decode(errors="replace").strip())

    def end_of_tick(self) -> tuple[float, float, float, bool]:
        """(rim speed, body speed, drive slip, diverged) of the last ``substeps(..., end=True)``."""
        rim, body, slip, diverged = self.state[N_LOW_STATE:N_STATE].tolist()
        return rim, body, slip, diverged != 0.0

    def loads(self) -> list[float]:
        return self._loads.tolist()

    def set_floor_friction(self, friction: float) -> None:
        self.doubles[self._floor] = friction

    def load_slider(self, slider) -> None:
        """The counters of ``slider`` (twin.slider.Slider) into the C state (after its reset)."""
        self.slider_state[:2] = (slider.n_refresh, slider.n_all_loaded)

    def store_slider(self, slider) -> None:
        """What the C refreshes read, into ``slider`` (its loads_n, slip_m_s and counters)."""
        st = self.slider_state.tolist()
        slider.n_refresh, slider.n_all_loaded = int(st[0]), int(st[1])
        nf = self._nf
        slider._loads, slider._slip = st[2 : 2 + nf], st[2 + nf :]

    def load_low(self, low) -> None:
        self.state[:N_LOW_STATE] = (low.delta_ref, low.v_ref, low.i_l, low.i_r, 1.0 if low._stopped else 0.0)

    def store_low(self, low) -> None:
        low.delta_ref, low.v_ref, low.i_l, low.i_r, stopped = self.state[:N_LOW_STATE].tolist()
        low._stopped = stopped != 0.0
        low._refs = None  # the Python update then writes ctrl again (the same numbers C wrote)
