"""Trailer tyres' vertical stiffness and damping as physical parameters (N/m, N s/m).

MuJoCo's contact with a positive ``solref`` (time constant, damping ratio) is a spring in *acceleration*
units: at rest its force is ``k d r / R`` with ``R = (1 - d) / d * A`` and ``A`` the contact's approximate
inverse inertia (``body_invweight0`` of the wheel's body), so the same time constant makes a wheel on a
light, compliant body (a castor's tread slide) an order of magnitude softer than one bolted to the deck.
With a negative ``solref = (-k', -b')`` and a constant impedance ``d`` (``solimp`` dmin = dmax) the normal
row's reference acceleration is ``-b'/d v - k'/d r`` and its force at rest ``k' r / ((1 - d) A)``: writing
``k' = (1 - d) A K`` and ``b' = (1 - d) A B`` for each pair gives every tyre the stiffness ``K`` (N/m) and
damping ``B`` (N s/m) of its trailer's ``<numeric name="tyre_vertical_stiffness_n_m">`` and
``tyre_vertical_damping_n_s_m``, whatever body it hangs on.

The friction rows (elliptic cone) keep a time-constant reference: the pair's ``solreffriction`` is the
tyre geom's positive ``solref`` from the MJCF. ``A`` depends on the masses, so :func:`apply_tyre_stiffness`
runs after every ``mj_setConst`` (payload changes included). Trailers without the numerics (the storage
box's feet) keep their MJCF contact.
"""

from __future__ import annotations

import mujoco
import numpy as np

from twin import names as tn
from twin.gap import tyre_stiffness_scales


def tyre_pairs(m: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(explicit pair ids, the trailer tyre geom of each): every trailer tyre's pairs with the ground."""
    pairs, geoms = [], []
    for p in range(m.npair):
        for g in (int(m.pair_geom1[p]), int(m.pair_geom2[p])):
            name = m.geom(g).name
            if (
                m.geom_group[g] == tn.GROUP_ROBOT_GROUND_CONTACT
                and name.startswith(tn.TRAILER)
                and not name.startswith(tn.TRAILER + tn.SKID_GEOM_PREFIX)
            ):
                pairs.append(p)
                geoms.append(g)
    return np.array(pairs, dtype=np.int64), np.array(geoms, dtype=np.int64)


def tyre_vertical_stiffness(m: mujoco.MjModel) -> tuple[float, float] | None:
    """(K N/m, B N s/m) of the trailer's tyres, None where the trailer has no such tyres."""
    try:
        return tn.numeric(m, tn.NUM_TYRE_VERTICAL_STIFFNESS), tn.numeric(m, tn.NUM_TYRE_VERTICAL_DAMPING)
    except KeyError:
        return None


def apply_tyre_stiffness(m: mujoco.MjModel) -> None:
    """Write each trailer tyre pair's ``solref`` so its normal stiffness / damping is the tyre's (module doc).

    Needs ``body_invweight0`` for the current masses (call after ``mj_setConst``)."""
    kb = tyre_vertical_stiffness(m)
    if kb is None:
        return
    pairs, geoms = tyre_pairs(m)
    if not len(pairs):
        return
    first = m.pair_solref[pairs, 0] > 0  # still the MJCF's time constant: it becomes the friction rows' reference
    m.pair_solreffriction[pairs[first]] = m.pair_solref[pairs[first]]
    d = m.pair_solimp[pairs, 1]
    if np.any(np.abs(m.pair_solimp[pairs, 0] - d) > 1e-12):
        raise ValueError("trailer tyre solimp needs dmin == dmax (a linear spring): see twin.supports")
    a = m.body_invweight0[m.geom_bodyid[geoms], 0]
    scale = (1.0 - d) * a
    spread = tyre_stiffness_scales(m, geoms)  # a drawn specimen's per-tyre factor (twin.gap), None when nominal
    if spread is not None:
        scale = scale * spread
    m.pair_solref[pairs, 0] = -scale * kb[0]
    m.pair_solref[pairs, 1] = -scale * kb[1]
