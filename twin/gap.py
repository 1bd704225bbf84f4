"""Reality gap: the ways a real trailer differs from its nominal MJCF, as physical mechanisms in MuJoCo.

A :class:`GapConfig` declares how far a specimen may depart from the drawing (spreads, plays, a slope); a
:class:`GapSpecimen` is one trailer drawn from it with a seed (``TwinConfig.seed`` unless ``specimen_seed`` is
set), so the twin that evaluates a model is a different physical specimen from the twins its dataset came from.
Every effect is model structure or a model parameter, no added force:

- **clevis yaw play**: a hinge (z) at the tow bar's clevis with range +-``clevis_yaw_play_rad``: the trailer turns
  freely against the bar inside the dead band and takes up at its ends (the joint limit). The hitch pin and the
  clevis pin are free in pitch already (``bar_pitch``, ``hitch_pitch``), so a pitch dead band there changes nothing;
- **hitch pin clearance**: a slide along the tow bar at the hitch pin with range +-``hitch_pin_clearance_m``: the
  bar's free travel in the pin's hole, taken up when the pull or push reverses;
- **castor swivel-friction spread**: a per-castor factor on the swivel bearing's dry friction law (``twin.castors``;
  read from the numeric ``gap/swivel_friction_scale/<joint>``);
- **castor trail spread**: each castor's tread offset (the trail) scaled;
- **tyre radius spread**: each trailer tyre's sphere radius scaled (the axle stays: a worn corner sits lower);
- **tyre stiffness spread**: a per-tyre factor on the vertical stiffness and damping (``twin.supports``; numeric
  ``gap/tyre_stiffness_scale/<geom>``);
- **rigid-wheel toe**: each rigid wheel's body turned about z (toe-in positive on either side);
- **floor slope**: gravity tilted by ``floor_slope_rad`` towards a downhill heading (a uniform inclined floor);
- **payload slide**: the plate stack on two slide joints (x, y in the deck) with dry friction
  ``payload_friction`` x its weight (joint ``frictionloss``), stopped by the deck's edge (joint range);
- **grip patches**: the floor tiled in square cells of ``grip_patch_size_m`` (the grid's offset drawn), a share
  ``grip_patch_fraction`` of them a patch (dust, a mop's trail, a polished strip) whose friction is the floor's x a
  drawn factor (:class:`GripPatches`; ``twin.sim`` writes it on every ground contact in a patch, as it writes
  ``TwinConfig.friction_patches``).

``GapConfig()`` (``none``) changes nothing: :func:`apply_to_spec` and :func:`apply_payload_gap` return at once.
Magnitudes and their sources: docs/twin.md "Reality gap".
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from ttutil.fields import param, spec_of
from twin import names as tn
from twin.errors import TwinConfigError

NUM_PREFIX = "gap/"
NUM_SWIVEL_SCALE = NUM_PREFIX + "swivel_friction_scale/"  # + the swivel joint's name
NUM_TYRE_STIFFNESS_SCALE = NUM_PREFIX + "tyre_stiffness_scale/"  # + the tyre geom's name
NUM_PAYLOAD_FRICTION = NUM_PREFIX + "payload_friction"
PLATE_SLIDE_JOINTS = (tn.PAYLOAD + "gap_slide_x", tn.PAYLOAD + "gap_slide_y")
CLEVIS_YAW_JOINT = tn.TRAILER + "gap_clevis_yaw"
HITCH_PIN_JOINT = tn.TRAILER + "gap_hitch_pin"
RIGID_WHEEL_PREFIX = "rigid_"  # rigid-axle wheel bodies: rigid_<corner>_wheel
SCALE_RANGE = (0.5, 2.0)  # a drawn factor is clipped to this: a real part is not zero or double-sized
# the plate's slide friction rows: as stiff as the castors' (their MJCF), so it sticks below mu m g
PLATE_SOLREF_FRICTION = (0.008, 1.0)
PLATE_SOLIMP_FRICTION = (0.995, 0.999, 0.001, 0.5, 2.0)
CLEVIS_PLAY_DAMPING = 0.01  # N m s/rad (N s/m for the pin's slide): the tow bar pins' own (bar_pitch's)
# the plays' end stops: steel on steel, as stiff as the 4 ms step allows (MuJoCo's shortest time constant, 2 steps)
PLAY_SOLREF_LIMIT = (0.008, 1.0)
# kg on each plate slide joint: keeps the dof's inertia regular when the payload is 0 kg (a massless plate); 1e-4 of
# a 10 kg stack
PLATE_SLIDE_ARMATURE = 1e-3


@dataclass(frozen=True)
class GapConfig:
    """How far the twin's trailer departs from its drawing. Spreads are 1-sigma relative (0.1 = 10 %)."""

    name: str = param("none", "profile name (what the registry calls it; not part of the physics)")
    clevis_yaw_play_rad: float = param(
        0.0, "half-width of the trailer's yaw dead band at the clevis", unit="rad", lo=0.0, hi=0.2
    )
    hitch_pin_clearance_m: float = param(
        0.0, "half-width of the tow bar's free travel along itself at the hitch pin", unit="m", lo=0.0, hi=0.01
    )
    castor_swivel_friction_spread: float = param(
        0.0, "1-sigma relative spread of each swivel's friction", lo=0.0, hi=1.0
    )
    castor_swivel_friction_factor: float = param(
        1.0, "mean factor on the swivels' friction (dry bearings > 1)", lo=0.5, hi=2.0
    )
    castor_trail_spread: float = param(0.0, "1-sigma relative spread of each castor's trail", lo=0.0, hi=0.5)
    tyre_radius_spread: float = param(0.0, "1-sigma relative spread of each trailer tyre's radius", lo=0.0, hi=0.2)
    tyre_radius_factor: float = param(1.0, "mean factor on the trailer tyres' radius (worn < 1)", lo=0.8, hi=1.1)
    tyre_stiffness_spread: float = param(
        0.0, "1-sigma relative spread of each tyre's vertical stiffness", lo=0.0, hi=1.0
    )
    rigid_toe_in_rad: float = param(
        0.0, "mean toe-in of each rigid wheel (negative: toe-out)", unit="rad", lo=-0.1, hi=0.1
    )
    rigid_toe_spread_rad: float = param(
        0.0, "1-sigma toe of each rigid wheel about the mean", unit="rad", lo=0.0, hi=0.1
    )
    floor_slope_rad: float = param(0.0, "uniform floor slope (gravity tilted)", unit="rad", lo=0.0, hi=0.2)
    floor_downhill_rad: float | None = param(
        None, "world heading of the downhill direction; None: drawn from the seed", unit="rad", lo=-1e3, hi=1e3
    )
    payload_friction: float = param(
        0.0, "plates-on-deck friction coefficient; 0: the payload is welded", lo=0.0, hi=2.0
    )
    grip_patch_fraction: float = param(
        0.0, "share of the floor's cells that are a grip patch (0: a uniform floor)", lo=0.0, hi=1.0
    )
    grip_patch_factor: float = param(1.0, "mean factor on the floor friction in a patch", lo=0.2, hi=1.5)
    grip_patch_spread: float = param(0.0, "1-sigma relative spread of each patch's factor", lo=0.0, hi=0.5)
    grip_patch_size_m: float = param(2.0, "side of the floor's square cells", unit="m", lo=0.25, hi=20.0)
    specimen_seed: int | None = param(None, "seed of the drawn specimen; None: the twin's seed")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "name" or (v is None and f.name in ("specimen_seed", "floor_downhill_rad")):
                continue
            if f.name == "specimen_seed":
                if isinstance(v, bool) or not isinstance(v, int):
                    raise TwinConfigError(f"gap.specimen_seed must be an integer or None, got {v!r}")
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise TwinConfigError(f"gap.{f.name} must be a finite number, got {v!r}")
            spec = spec_of(f)
            if spec is not None:
                try:
                    spec.check(f"gap.{f.name}", v)
                except ValueError as exc:
                    raise TwinConfigError(str(exc)) from None

    @property
    def is_none(self) -> bool:
        return dataclasses.replace(self, name="none", specimen_seed=None) == GapConfig()


# Named sets; the numbers' sources are in docs/twin.md "Reality gap".
REGISTRY: dict[str, GapConfig] = {
    "none": GapConfig(),
    "typical": GapConfig(
        name="typical",
        clevis_yaw_play_rad=0.01,
        hitch_pin_clearance_m=0.0001,
        castor_swivel_friction_spread=0.25,
        castor_trail_spread=0.03,
        tyre_radius_spread=0.01,
        tyre_stiffness_spread=0.15,
        rigid_toe_spread_rad=0.005,
        floor_slope_rad=0.01,
        payload_friction=0.4,
        grip_patch_fraction=0.2,
        grip_patch_factor=0.7,
        grip_patch_spread=0.15,
    ),
    "worn": GapConfig(
        name="worn",
        clevis_yaw_play_rad=0.03,
        hitch_pin_clearance_m=0.001,
        castor_swivel_friction_spread=0.5,
        castor_swivel_friction_factor=1.5,
        castor_trail_spread=0.06,
        tyre_radius_spread=0.03,
        tyre_radius_factor=0.97,
        tyre_stiffness_spread=0.25,
        rigid_toe_in_rad=0.005,
        rigid_toe_spread_rad=0.015,
        floor_slope_rad=0.02,
        payload_friction=0.15,
        grip_patch_fraction=0.35,
        grip_patch_factor=0.55,
        grip_patch_spread=0.2,
    ),
}


def load(name: str, **overrides: Any) -> GapConfig:
    """The named set with some fields replaced; TwinConfigError (one line) on an unknown name or field."""
    if name not in REGISTRY:
        raise TwinConfigError(f"unknown gap profile {name!r}; valid: {', '.join(REGISTRY)}")
    known = {f.name for f in dataclasses.fields(GapConfig)}
    bad = sorted(set(overrides) - known)
    if bad:
        raise TwinConfigError(f"unknown gap field {bad[0]!r}; valid: {', '.join(sorted(known))}")
    return dataclasses.replace(REGISTRY[name], **overrides)


def from_value(value: Any) -> GapConfig:
    """A scenario's ``gap``: a profile name, or a table with an optional ``profile`` (default none) and overrides."""
    if isinstance(value, GapConfig):
        return value
    if isinstance(value, str):
        return load(value)
    if isinstance(value, dict):
        kw = dict(value)
        profile = kw.pop("profile", "none")
        if not isinstance(profile, str):
            raise TwinConfigError(f"gap.profile must be a profile name, got {profile!r}")
        return load(profile, **kw)
    raise TwinConfigError(f"gap must be a profile name or a table, got {type(value).__name__}")


@dataclass(frozen=True)
class GapSpecimen:
    """One drawn trailer: each factor or angle keyed by the (prefixed) joint, body or geom it applies to."""

    clevis_yaw_play_rad: float
    hitch_pin_clearance_m: float
    swivel_friction_scale: dict[str, float]  # swivel joint -> factor
    trail_scale: dict[str, float]  # castor tread body -> factor on its offset
    tyre_radius_scale: dict[str, float]  # tyre geom -> factor
    tyre_stiffness_scale: dict[str, float]  # tyre geom -> factor
    toe_in_rad: dict[str, float]  # rigid wheel body -> toe-in
    gravity: tuple[float, float, float]  # m/s^2, world
    payload_friction: float
    grip: GripPatches | None = None  # the floor's patches (None: a uniform floor)


GRIP_FACTOR_RANGE = (0.2, 1.5)  # a drawn patch factor is clipped to this (GapConfig.grip_patch_factor's bounds)


def _cell_entropy(i: int) -> int:
    """A cell index as a non-negative integer (SeedSequence takes no negatives): 0, -1, 1, -2, ... -> 0, 1, 2, 3."""
    return 2 * i if i >= 0 else -2 * i - 1


@dataclass(frozen=True)
class GripPatches:
    """The floor's grip patches: square cells of ``cell_m`` from ``origin_m`` (world), each one a patch with
    probability ``fraction``, a patch's factor on the floor friction drawn once about ``factor`` (``spread``
    1-sigma relative). A cell's draw is its own (seeded by the cell's indices), so the floor is the same wherever
    the rig drives and however far; :meth:`factor_at` caches each cell it has seen."""

    cell_m: float
    fraction: float
    factor: float
    spread: float
    seed: int
    origin_m: tuple[float, float]
    _cache: dict[tuple[int, int], float] = dataclasses.field(default_factory=dict, compare=False, repr=False)

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """The (i, j) cell that holds the world point (x, y)."""
        return (
            math.floor((x - self.origin_m[0]) / self.cell_m),
            math.floor((y - self.origin_m[1]) / self.cell_m),
        )

    def cell_factor(self, i: int, j: int) -> float:
        """The factor on the floor friction in cell (i, j): 1.0 off the patches."""
        f = self._cache.get((i, j))
        if f is None:
            r = np.random.default_rng(np.random.SeedSequence([self.seed, 0x6A9, 7, _cell_entropy(i), _cell_entropy(j)]))
            u, z = r.random(), r.standard_normal()
            f = 1.0
            if u < self.fraction:
                f = float(np.clip(self.factor * (1.0 + self.spread * z), *GRIP_FACTOR_RANGE))
            self._cache[(i, j)] = f
        return f

    def factor_at(self, x: float, y: float) -> float:
        """The factor on the floor friction at the world point (x, y)."""
        return self.cell_factor(*self.cell_of(x, y))


def grip_patches(gap: GapConfig, seed: int) -> GripPatches | None:
    """The floor's patches of the specimen drawn with ``seed`` (``gap.specimen_seed`` first); None without any."""
    if gap.grip_patch_fraction <= 0.0:
        return None
    s = int(gap.specimen_seed if gap.specimen_seed is not None else seed)
    r = np.random.default_rng(np.random.SeedSequence([s, 0x6A9, 8]))
    origin = r.uniform(0.0, gap.grip_patch_size_m, size=2)
    return GripPatches(
        gap.grip_patch_size_m,
        gap.grip_patch_fraction,
        gap.grip_patch_factor,
        gap.grip_patch_spread,
        s,
        (float(origin[0]), float(origin[1])),
    )


# Each mechanism's fields and their 'off' values: GapConfig.without(name) switches one off, the others drawn as before
# (each mechanism has its own random stream). The experiments' gap-effect ablation runs each one off.
EFFECTS: dict[str, dict[str, Any]] = {
    "clevis_yaw_play": {"clevis_yaw_play_rad": 0.0},
    "hitch_pin_clearance": {"hitch_pin_clearance_m": 0.0},
    "castor_swivel_friction": {"castor_swivel_friction_spread": 0.0, "castor_swivel_friction_factor": 1.0},
    "castor_trail": {"castor_trail_spread": 0.0},
    "tyre_radius": {"tyre_radius_spread": 0.0, "tyre_radius_factor": 1.0},
    "tyre_stiffness": {"tyre_stiffness_spread": 0.0},
    "rigid_toe": {"rigid_toe_in_rad": 0.0, "rigid_toe_spread_rad": 0.0},
    "floor_slope": {"floor_slope_rad": 0.0},
    "payload_slide": {"payload_friction": 0.0},
    "grip_patches": {"grip_patch_fraction": 0.0},
}


def without(gap: GapConfig, effect: str) -> GapConfig:
    """``gap`` with one mechanism of :data:`EFFECTS` switched off (TwinConfigError on an unknown name)."""
    if effect not in EFFECTS:
        raise TwinConfigError(f"unknown gap effect {effect!r}; valid: {', '.join(EFFECTS)}")
    return dataclasses.replace(gap, **EFFECTS[effect])


def active_effects(gap: GapConfig, spec: mujoco.MjSpec | None = None) -> list[str]:
    """The mechanisms of :data:`EFFECTS` that ``gap`` switches on, in their order; with ``spec`` (a composed twin)
    only those its trailer has parts for (no toe without rigid wheels, no castor spread without castors)."""
    out = [e for e in EFFECTS if without(gap, e) != gap]
    if spec is None:
        return out
    swivels, treads, tyres, rigid = _trailer_parts(spec)
    parts = {
        "castor_swivel_friction": swivels,
        "castor_trail": treads,
        "tyre_radius": tyres,
        "tyre_stiffness": tyres,
        "rigid_toe": rigid,
    }
    return [e for e in out if parts.get(e, [e])]


def _factor(rng: np.random.Generator, mean: float, spread: float) -> float:
    return float(np.clip(mean * (1.0 + spread * rng.standard_normal()), *SCALE_RANGE))


def _trailer_parts(spec: mujoco.MjSpec) -> tuple[list[str], list[str], list[str], list[str]]:
    """(swivel joints, castor tread bodies, tyre geoms, rigid wheel bodies) of the trailer, sorted by name."""
    t = tn.TRAILER
    swivels = sorted(j.name for j in spec.joints if j.name.startswith(t + tn.SWIVEL_JOINT_PREFIX))
    treads = sorted(b.name for b in spec.bodies if b.name.startswith(t) and b.name.endswith("_tread"))
    tyres = sorted(
        g.name
        for g in spec.geoms
        if g.name.startswith(t)
        and g.group == tn.GROUP_ROBOT_GROUND_CONTACT
        and not g.name.startswith(t + tn.SKID_GEOM_PREFIX)
    )
    rigid = sorted(
        b.name for b in spec.bodies if b.name.startswith(t + RIGID_WHEEL_PREFIX) and b.name.endswith("_wheel")
    )
    return swivels, treads, tyres, rigid


def sample(gap: GapConfig, spec: mujoco.MjSpec, seed: int) -> GapSpecimen:
    """Draw one specimen of the trailer in ``spec`` (deterministic in ``seed``, one stream per mechanism)."""
    s = int(gap.specimen_seed if gap.specimen_seed is not None else seed)
    swivels, treads, tyres, rigid = _trailer_parts(spec)

    def rng(tag: int) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence([s, 0x6A9, tag]))

    r = rng(1)
    swivel = {j: _factor(r, gap.castor_swivel_friction_factor, gap.castor_swivel_friction_spread) for j in swivels}
    r = rng(2)
    trail = {b: _factor(r, 1.0, gap.castor_trail_spread) for b in treads}
    r = rng(3)
    radius = {g: _factor(r, gap.tyre_radius_factor, gap.tyre_radius_spread) for g in tyres}
    r = rng(4)
    stiff = {g: _factor(r, 1.0, gap.tyre_stiffness_spread) for g in tyres}
    r = rng(5)
    toe = {b: float(gap.rigid_toe_in_rad + gap.rigid_toe_spread_rad * r.standard_normal()) for b in rigid}
    r = rng(6)
    downhill = float(r.uniform(-math.pi, math.pi)) if gap.floor_downhill_rad is None else gap.floor_downhill_rad
    g0 = float(np.linalg.norm(spec.option.gravity))
    a = gap.floor_slope_rad
    gravity = (
        g0 * math.sin(a) * math.cos(downhill),
        g0 * math.sin(a) * math.sin(downhill),
        -g0 * math.cos(a),
    )
    return GapSpecimen(
        gap.clevis_yaw_play_rad,
        gap.hitch_pin_clearance_m,
        swivel,
        trail,
        radius,
        stiff,
        toe,
        gravity,
        gap.payload_friction,
        grip_patches(gap, seed),
    )


def apply_to_spec(spec: mujoco.MjSpec, gap: GapConfig | str | dict, seed: int) -> GapSpecimen | None:
    """Build the drawn specimen's mechanisms into the composed spec (nothing for ``none``). ``gap``: a GapConfig or
    what :func:`from_value` reads (a profile name, a table)."""
    gap = from_value(gap)
    if gap.is_none:
        return None
    sp = sample(gap, spec, seed)
    if sp.clevis_yaw_play_rad > 0:
        pitch = spec.joint(tn.HITCH_PITCH_JOINT)
        spec.body(tn.TRAILER_BODY).add_joint(
            name=CLEVIS_YAW_JOINT,
            type=mujoco.mjtJoint.mjJNT_HINGE,
            pos=list(pitch.pos),
            axis=[0.0, 0.0, 1.0],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            range=[-sp.clevis_yaw_play_rad, sp.clevis_yaw_play_rad],
            damping=CLEVIS_PLAY_DAMPING,
            solref_limit=list(PLAY_SOLREF_LIMIT),
        )
    if sp.hitch_pin_clearance_m > 0:
        spec.body(tn.TOW_BAR_BODY).add_joint(
            name=HITCH_PIN_JOINT,
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[1.0, 0.0, 0.0],  # along the bar (after its yaw and pitch at the hitch)
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            range=[-sp.hitch_pin_clearance_m, sp.hitch_pin_clearance_m],
            damping=CLEVIS_PLAY_DAMPING,
            solref_limit=list(PLAY_SOLREF_LIMIT),
        )
    for j, f in sp.swivel_friction_scale.items():
        if f != 1.0:
            spec.add_numeric(name=NUM_SWIVEL_SCALE + j, data=[f])
    for b, f in sp.trail_scale.items():
        body = spec.body(b)
        body.pos = [body.pos[0] * f, body.pos[1], body.pos[2]]
    for g, f in sp.tyre_radius_scale.items():
        geom = spec.geom(g)
        geom.size = [geom.size[0] * f, geom.size[1], geom.size[2]]
    for g, f in sp.tyre_stiffness_scale.items():
        if f != 1.0:
            spec.add_numeric(name=NUM_TYRE_STIFFNESS_SCALE + g, data=[f])
    for b, toe in sp.toe_in_rad.items():
        body = spec.body(b)
        left = body.pos[1] > 0
        yaw = -toe if left else toe  # toe-in turns each wheel's front towards the centre line
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]), np.array(body.quat))
        body.quat = q.tolist()
    spec.option.gravity = list(sp.gravity)
    if sp.payload_friction > 0:
        plate = spec.body(tn.PLATE_BODY)
        for name, axis in zip(PLATE_SLIDE_JOINTS, ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), strict=True):
            plate.add_joint(
                name=name,
                type=mujoco.mjtJoint.mjJNT_SLIDE,
                axis=axis,
                limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                range=[-1.0, 1.0],  # the deck's edge: written with the payload (apply_payload_gap)
                armature=PLATE_SLIDE_ARMATURE,
                solref_friction=list(PLATE_SOLREF_FRICTION),
                solimp_friction=list(PLATE_SOLIMP_FRICTION),
            )
        spec.add_numeric(name=NUM_PAYLOAD_FRICTION, data=[sp.payload_friction])
    return sp


def _numeric_or_none(m: mujoco.MjModel, name: str) -> float | None:
    try:
        return float(m.numeric(name).data[0])
    except KeyError:
        return None


def swivel_friction_scales(m: mujoco.MjModel, swivel_dofs: list[int]) -> list[float]:
    """Each swivel dof's factor on its bearing's friction law (1.0 where the specimen has none)."""
    return [
        s if (s := _numeric_or_none(m, NUM_SWIVEL_SCALE + m.joint(int(m.dof_jntid[d])).name)) is not None else 1.0
        for d in swivel_dofs
    ]


def tyre_stiffness_scales(m: mujoco.MjModel, geoms: np.ndarray) -> np.ndarray | None:
    """Each tyre geom's factor on its vertical stiffness and damping, None where no tyre has one."""
    found = [_numeric_or_none(m, NUM_TYRE_STIFFNESS_SCALE + m.geom(int(g)).name) for g in geoms]
    if all(f is None for f in found):
        return None
    return np.array([1.0 if f is None else f for f in found])


def apply_payload_gap(
    m: mujoco.MjModel, plate_body: int, plate_radius_m: float, deck_half_m: tuple[float, float]
) -> None:
    """The sliding plate stack's dry friction (mu x its weight) and its travel to the deck's edge; nothing unless
    the specimen's payload slides. Runs wherever the payload is written (``twin.compose.apply_payload``)."""
    mu = _numeric_or_none(m, NUM_PAYLOAD_FRICTION)
    if mu is None:
        return
    mass = float(m.body_mass[plate_body])
    g_normal = abs(float(m.opt.gravity[2]))
    mount = m.body_pos[plate_body]  # the stack's centre, placed by apply_payload (deck frame)
    for k, name in enumerate(PLATE_SLIDE_JOINTS):
        j = m.joint(name).id
        m.dof_frictionloss[m.jnt_dofadr[j]] = mu * mass * g_normal
        # deck frame: the footprint is centred on the payload mount site; body_pos[k] - mount offset
        half = deck_half_m[k] - plate_radius_m
        offset = float(mount[k]) - float(_mount_site_offset(m, k))
        lo, hi = -half - offset, half - offset
        m.jnt_range[j] = (min(lo, 0.0), max(hi, 0.0))


def _mount_site_offset(m: mujoco.MjModel, k: int) -> float:
    return float(m.site_pos[m.site(tn.PAYLOAD_MOUNT_SITE).id][k])
