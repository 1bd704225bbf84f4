"""Isotropic dry (Coulomb) friction for trailer feet that slide on the floor (the storage box).

Why not MuJoCo's contact friction: with the pyramidal cone the friction limit is a square in the contact
frame, and for a plane contact that frame is fixed in the world, so a box dragged at 45 deg to the floor's
axes sees a different drag than one dragged along them; and sliding contacts chatter (the measurements:
docs/twin.md, "Storage box"). The elliptic cone is isotropic, but it is a global option and it makes the
HUNTER's driven sphere wheels slip (``assets/mjcf/scenes/README.md``).

Mechanism (here): a sliding foot's contact is frictionless (``condim="1"``: the normal force only, which
does not chatter), and its dry friction is produced by two MuJoCo actuators with a **site transmission**
at the foot's contact point (site ``slide_<foot>``), one along each of the site's x and y axes
(``slide_<foot>_x``, ``slide_<foot>_y``, ``gear`` (1 0 0 0 0 0) / (0 1 0 0 0 0)). A site actuator's velocity
is the site's velocity along its axis, and its affine bias ``biasprm = (0, 0, -c)`` is a damper
``F = -c v``, clipped to its force range. At every low-level tick of the twin (50 Hz by default,
``Twin.step``), :meth:`Slider.refresh` reads each foot's actual contact normal force ``N_i`` (``efc_force``
of its contacts), its friction coefficient ``mu_i`` and its slip velocity ``v_i`` (the two actuator
velocities) and writes, for both of the foot's actuators,

    c_i = mu_i N_i / v_lin,i,   v_lin,i = max(v_s, mu_i g dt)

and the force ranges below. So ``F_i = -c_i v_i`` (the same ``c_i`` on both axes: antiparallel to the slip)
below the stiction speed ``v_lin``, and the force range's ``mu_i N_i`` above it: Coulomb friction at every
physics step between refreshes, whatever the box's heading or the floor's axes (isotropic by
construction). ``integrator="implicitfast"`` integrates an unclipped actuator's velocity term implicitly,
so the stiff damper is stable at the 2 ms physics step (explicit Euler diverges); a clipped actuator is an
explicit constant force (MuJoCo 4.0.1 drops a clamped actuator's derivative; tested), and ``v_lin >= mu g dt``
(the speed Coulomb friction takes out in one physics step) guarantees that it cannot carry a foot through
zero into the opposite clip (no limit cycle at rest).

- **Force limits** (``actuator_forcerange``): a per-axis clamp is a rectangle. While a foot slides
  (``|v_i| >= v_lin``) the rectangle's corner is put at ``mu_i N_i v_i / |v_i|``: the force is exactly
  ``mu_i N_i`` along the sliding direction and never exceeds ``mu_i N_i`` in any direction (every point of
  that rectangle lies inside the friction circle; if the slip turns within a tick the force stays in it).
  In stiction (``|v_i| < v_lin``) the limits are ``mu_i N_i`` on each axis.
- **Stiction**: below ``v_lin`` the friction is the damper: a tangential load ``F < mu_i N_i`` makes the foot
  creep at ``F v_lin / (mu_i N_i)``; a load above ``mu_i N_i`` makes it slide. ``v_s`` is
  ``<numeric name="slide_stiction_speed_m_s">``; on the box (4 ms step) ``v_lin`` is 8.8 mm/s at floor friction 0.5 and
  14-18 mm/s at 0.8-1.0 (``mu g dt`` binds). The one departure from a friction circle: a break-away
  along a diagonal of the box's axes can be resisted by up to ``sqrt(2) mu_i N_i`` until the next refresh
  (at most one low-level tick) switches the foot to sliding.
- **Friction coefficient** ``mu_i``: the foot geom's own coefficient (``geom_friction[:, 0]``), which the
  twin writes from the floor friction, the trailer's ``skid_friction_scale`` and any friction patch.
- The friction acts along the box's axes at the contact point, so it lies in the floor's plane while the
  box is level (on the bumpy pavers it tilts by 0.4 deg median, 0.9 deg at most: cos 0.9 deg = 0.9999).
- ``N_i`` and the sliding direction are those of the last refresh (at most 20 ms old).

Any trailer declares a foot sliding with a ``condim="1"`` geom ``skid_<foot>``, a site ``slide_<foot>`` at
its contact point and the two actuators, declared as one block of x, y pairs
(``assets/mjcf/storage_box/storage_box.xml``). The refresh runs at every low-level tick, so it works on
Python floats (a handful of feet and contacts: cheaper than numpy calls on 4-element arrays, the same
IEEE operations) and writes the actuators' parameters in two array assignments.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from twin import names as tn
from twin.errors import TwinConfigError

__all__ = ["SlidingFeet", "Slider", "sliding_feet"]

DEFAULT_STICTION_SPEED_M_S = 0.005


@dataclass(frozen=True)
class SlidingFeet:
    """The trailer's sliding feet: per foot its name, skid geom, slide site and x / y friction actuators."""

    names: tuple[str, ...]
    geoms: tuple[int, ...]
    sites: tuple[int, ...]
    act_x: tuple[int, ...]
    act_y: tuple[int, ...]


def sliding_feet(m: mujoco.MjModel) -> SlidingFeet:
    """Every foot declared sliding: actuator ``slide_<foot>_x`` (and ``_y``) on site ``slide_<foot>``, geom
    ``skid_<foot>``. TwinConfigError (one line) on an inconsistent declaration."""
    prefix = tn.TRAILER + tn.SLIDE_PREFIX
    names, geoms, sites, ax, ay = [], [], [], [], []
    for a in range(m.nu):
        name = m.actuator(a).name
        if not (name.startswith(prefix) and name.endswith("_x")):
            continue
        foot = name[len(prefix) : -2]
        try:
            a_y = int(m.actuator(f"{prefix}{foot}_y").id)
            g = int(m.geom(f"{tn.TRAILER}{tn.SKID_GEOM_PREFIX}_{foot}").id)
        except KeyError as e:
            raise TwinConfigError(
                f"sliding foot {foot!r}: needs actuators {prefix}{foot}_x/_y and a geom skid_{foot}"
            ) from e
        site = int(m.actuator_trnid[a, 0])
        for act, axis in ((a, 0), (a_y, 1)):
            want = np.zeros(6)
            want[axis] = 1.0
            if m.actuator_trntype[act] != mujoco.mjtTrn.mjTRN_SITE or int(m.actuator_trnid[act, 0]) != site:
                raise TwinConfigError(f"sliding foot {foot!r}: both actuators must act on site {prefix}{foot}")
            if not np.array_equal(m.actuator_gear[act], want):
                raise TwinConfigError(
                    f"sliding foot {foot!r}: actuator {m.actuator(act).name} needs gear {want.tolist()}"
                )
        if int(m.geom_condim[g]) != 1:
            raise TwinConfigError(
                f"sliding foot {foot!r}: geom skid_{foot} must be condim 1 (the slider is its friction)"
            )
        names.append(foot)
        geoms.append(g)
        sites.append(site)
        ax.append(a)
        ay.append(a_y)
    # one block of actuators, x then y for each foot: the refresh writes them through array views
    if ax and (ay != [a + 1 for a in ax] or ax != list(range(ax[0], ax[0] + 2 * len(ax), 2))):
        raise TwinConfigError(
            "sliding feet: declare their actuators as one block, slide_<foot>_x then slide_<foot>_y for each foot"
        )
    return SlidingFeet(tuple(names), tuple(geoms), tuple(sites), tuple(ax), tuple(ay))


def stiction_speed_m_s(m: mujoco.MjModel) -> float:
    return tn.numeric(m, tn.NUM_SLIDE_STICTION_SPEED, DEFAULT_STICTION_SPEED_M_S)


class Slider:
    """Writes the sliding feet's friction actuators from their contact loads and slip speeds (module doc)."""

    def __init__(self, m: mujoco.MjModel, feet: SlidingFeet) -> None:
        self.m = m
        self.feet = feet
        self.v_s = stiction_speed_m_s(m)
        if not self.v_s > 0.0:
            raise TwinConfigError(f"{tn.NUM_SLIDE_STICTION_SPEED} must be > 0, got {self.v_s}")
        n = len(feet.geoms)
        self._geoms = np.array(feet.geoms, dtype=int)
        self._slot_of_geom = np.zeros(m.ngeom, dtype=int)
        self._slot_of_geom[self._geoms] = np.arange(1, n + 1)
        # explicit pairs only (the composed twin zeroes every contype/conaffinity): their condim is checked here
        # once; feet that can also touch through the bitmasks get the check at every refresh
        for p in range(m.npair):
            if (m.pair_geom1[p] in feet.geoms or m.pair_geom2[p] in feet.geoms) and int(m.pair_dim[p]) != 1:
                raise TwinConfigError(
                    f"contact pair {p} of a sliding foot has condim {int(m.pair_dim[p])}: it must be 1 (contact "
                    "friction would add to the slider's)"
                )
        self._check_dims = bool(np.any(m.geom_contype[self._geoms] | m.geom_conaffinity[self._geoms]))
        self._body = int(m.geom_bodyid[feet.geoms[0]]) if n else 0
        self._g_dt = -float(m.opt.gravity[2]) * float(m.opt.timestep)
        a0 = feet.act_x[0] if n else 0
        self._acts = slice(a0, a0 + 2 * n)  # the feet's actuators: one block, (x, y) per foot (sliding_feet)
        # views into the model's arrays (written in place at every refresh)
        self._bias_flat = m.actuator_biasprm[self._acts, 2]  # -c of each actuator (x, y per foot)
        self._range_flat = m.actuator_forcerange[self._acts].reshape(-1)  # (lower, upper) of each actuator
        assert np.shares_memory(self._range_flat, m.actuator_forcerange)  # a view: written in place
        self._mu = m.geom_friction[:, 0]  # view: the coefficients the twin writes
        self._d: mujoco.MjData | None = None
        self._vel = self._vx = self._vy = np.zeros(0)
        self._geoms_list = list(feet.geoms)
        self._slot_list = self._slot_of_geom.tolist()
        self._ax = np.array(feet.act_x, dtype=int)
        self._ay = np.array(feet.act_y, dtype=int)
        # the feet's friction coefficients as one view when their geoms are consecutive (a slice's tolist is cheaper
        # than a fancy index); their stiction speeds v_lin, recomputed only when a coefficient changes
        g0 = feet.geoms[0] if n else 0
        consecutive = list(feet.geoms) == list(range(g0, g0 + n))
        self._mu_feet = self._mu[g0 : g0 + n] if consecutive else None
        self._mu_seen: list[float] = []
        self._v_lin: list[float] = []
        self._n = n
        self._loads: list[float] = [0.0] * n  # each foot's load and (v_x, v_y) at the last refresh
        self._slip: list[float] = [0.0] * (2 * n)
        self.n_refresh = 0
        self.n_all_loaded = 0

    def __len__(self) -> int:
        return len(self.feet.geoms)

    def reset(self) -> None:
        """Stiction at each foot's share of the weight of the body carrying the feet (and its subtree: the
        payload), until the first refresh reads the actual contact loads."""
        share = float(self.m.body_subtreemass[self._body]) * -float(self.m.opt.gravity[2]) / max(len(self), 1)
        self._loads = [share] * len(self)
        self._slip = [0.0] * (2 * len(self))
        self.n_refresh = 0
        self.n_all_loaded = 0
        self._write(self.loads_n, self.slip_m_s)

    def refresh(self, d: mujoco.MjData) -> None:
        """Read each foot's contact normal force and slip velocity now and write the friction they imply."""
        if self._check_dims:
            con = d.contact
            foot = self._slot_of_geom[con.geom.ravel()]
            slot = foot[0::2] + foot[1::2]
            if (con.dim[slot > 0] != 1).any():
                raise TwinConfigError(
                    f"a sliding foot's contact has condim {int(con.dim[slot > 0].max())}: it must be 1 (contact "
                    "friction would add to the slider's; give the foot geom the higher priority)"
                )
        # condim 1: each contact's one constraint row is its normal force, summed per foot in contact order
        # (the same additions as a bincount over the contacts); Python floats: a handful of feet and contacts
        loads = [0.0] * self._n
        if d.ncon:
            con = d.contact
            slot_of, efc = self._slot_list, d.efc_force
            for (g1, g2), a in zip(con.geom.tolist(), con.efc_address.tolist(), strict=True):
                k = slot_of[g1] + slot_of[g2]  # 1 + foot index (a contact touches at most one foot), 0: not a foot
                if k and a >= 0:
                    loads[k - 1] += efc.item(a)
        if d is not self._d:  # views into this MjData's fixed-size arrays, made once
            vel = d.actuator_velocity[self._acts]
            self._d, self._vel, self._vx, self._vy = d, vel, vel[0::2], vel[1::2]
        v = self._vel.tolist()  # (x, y) per foot
        self._loads, self._slip = loads, v  # loads_n / slip_m_s, made into arrays when read
        self.n_refresh += 1
        self.n_all_loaded += all(loads)  # normal forces are >= 0: all > 0
        self._write_floats(loads, v, np.hypot(self._vx, self._vy).tolist())

    @property
    def loads_n(self) -> np.ndarray:
        """(n,) each foot's contact normal force (N) at the last refresh (at reset: its share of the weight)."""
        return np.array(self._loads)

    @property
    def slip_m_s(self) -> np.ndarray:
        """(n, 2) each foot's slip velocity (v_x, v_y) along its site's axes at the last refresh."""
        return np.array(self._slip).reshape(-1, 2)

    def _write(self, loads_n: np.ndarray, slip_m_s: np.ndarray) -> None:
        s = np.asarray(slip_m_s, float)
        self._write_floats(np.asarray(loads_n, float).tolist(), s.ravel().tolist(), np.hypot(s[:, 0], s[:, 1]).tolist())

    def _write_floats(self, loads_n: list[float], vel: list[float], speed: list[float]) -> None:
        # per foot i: f_max = mu_i N_i, v_lin = max(mu_i g dt, v_s) (linear_zone_m_s), damper c = f_max / v_lin
        # (above v_lin the force range is what binds: Coulomb friction); force limits mu N per axis in stiction
        # (|v| < v_lin), the rectangle with its corner at mu N v/|v| while sliding (|F| <= mu N everywhere).
        # Python floats on a handful of feet, the same IEEE operations as the numpy expressions they replace
        # (np.hypot kept for |v|): in stiction min(1, |v_axis| / v_lin) is 1, while sliding |v_axis| / |v| <= 1
        mu = self._mu_feet.tolist() if self._mu_feet is not None else self._mu[self._geoms].tolist()
        if mu != self._mu_seen:  # the twin wrote new coefficients (floor friction, a patch): new stiction speeds
            g_dt, v_s = self._g_dt, self.v_s
            self._v_lin = [mu_i * g_dt if mu_i * g_dt > v_s else v_s for mu_i in mu]
            self._mu_seen = mu
        bias: list[float] = []
        rng: list[float] = []
        i = 0
        for mu_i, n_i, sp, v_lin in zip(mu, loads_n, speed, self._v_lin, strict=True):
            f_max = mu_i * n_i
            c = -(f_max / v_lin)
            bias += (c, c)
            if sp < v_lin:
                rng += (-f_max, f_max, -f_max, f_max)
            else:
                lx = f_max * (abs(vel[i]) / sp)
                ly = f_max * (abs(vel[i + 1]) / sp)
                rng += (-lx, lx, -ly, ly)
            i += 2
        self._bias_flat[:] = bias
        self._range_flat[:] = rng

    def linear_zone_m_s(self) -> np.ndarray:
        """Each foot's stiction speed: ``max(v_s, mu_i g dt)``, at least the speed Coulomb friction takes out in one
        physics step, so that the saturated (explicit) force cannot carry a foot through zero into a limit cycle."""
        return np.maximum(self.v_s, self.m.geom_friction[self._geoms, 0] * self._g_dt)

    def forces_world_n(self, d: mujoco.MjData) -> np.ndarray:
        """(n, 3) friction force on each foot now, in world axes (from ``actuator_force``; after mj_step it is the
        force of the last physics step)."""
        f = d.actuator_force
        xm = d.site_xmat[list(self.feet.sites)].reshape(-1, 3, 3)
        return f[self._ax][:, None] * xm[:, :, 0] + f[self._ay][:, None] * xm[:, :, 1]

    def all_loaded_fraction(self) -> float:
        """Share of the refreshes since reset at which every foot carried a contact load (> 0)."""
        return self.n_all_loaded / self.n_refresh if self.n_refresh else float("nan")
