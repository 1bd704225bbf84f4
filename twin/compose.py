"""Compose scene + vehicle + trailer + payload + obstacles with mujoco.MjSpec and compile.

Structural choices (which trailer, terrain, how many obstacles) live in the spec and recompile;
parametric ones (payload mass and position, friction, terrain elevations) are written into the
compiled model by the functions at the bottom (dm_control composer's MJCFVariator/PhysicsVariator
split).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from twin import names as tn
from twin.castors import TrailerWheels, apply_castor_friction, contact_normal_forces_n, settle_at_rest, trailer_wheels
from twin.config import BoxObstacle, CircleObstacle, TwinConfig
from twin.errors import TwinConfigError
from twin.gap import apply_payload_gap, apply_to_spec
from twin.slider import SlidingFeet, sliding_feet
from twin.terrain import write_bumpy_terrain
from twin.trailers import trailer_file


def _load(path) -> mujoco.MjSpec:
    return mujoco.MjSpec.from_file(str(path))


def build_spec(cfg: TwinConfig) -> mujoco.MjSpec:
    """The structural model for a config (no parametric values applied yet)."""
    scene = _load(tn.SCENE_FILES[cfg.terrain])
    scene.modelname = f"twin_{cfg.trailer}_{cfg.terrain}"
    scene.option.timestep = cfg.physics_dt_s
    scene.attach(_load(tn.VEHICLE_FILE), prefix=tn.VEHICLE, frame=scene.worldbody.add_frame())
    scene.attach(_load(trailer_file(cfg.trailer)), prefix=tn.TRAILER, site=scene.site(tn.HITCH_SITE))
    scene.attach(_load(tn.PAYLOAD_FILE), prefix=tn.PAYLOAD, site=scene.site(tn.PAYLOAD_MOUNT_SITE))
    _add_static_obstacles(scene, cfg.obstacles)
    _add_dynamic_obstacles(scene, cfg.dynamic)
    _explicit_contact_pairs(scene)
    apply_to_spec(scene, cfg.gap, cfg.seed)  # the drawn trailer specimen (twin.gap; nothing for gap none)
    return scene


def _mixed_pair(spec: mujoco.MjSpec, a: mujoco.MjsGeom, b: mujoco.MjsGeom) -> None:
    """Add the explicit pair (a, b) with the parameters MuJoCo's dynamic contact would mix for it.

    Mixing (MuJoCo "Contact parameters"): the geom with the higher ``priority`` gives every parameter;
    at equal priority condim and friction are the maxima and solref/solimp the solmix-weighted means.
    """
    if a.priority != b.priority:
        hi = a if a.priority > b.priority else b
        condim, fr = hi.condim, np.array(hi.friction, dtype=float)
        solref, solimp = np.array(hi.solref, dtype=float), np.array(hi.solimp, dtype=float)
    else:
        condim = max(a.condim, b.condim)
        fr = np.maximum(np.array(a.friction, dtype=float), np.array(b.friction, dtype=float))
        wa = a.solmix / (a.solmix + b.solmix) if a.solmix + b.solmix > 0 else 0.5
        solref = wa * np.array(a.solref, dtype=float) + (1 - wa) * np.array(b.solref, dtype=float)
        solimp = wa * np.array(a.solimp, dtype=float) + (1 - wa) * np.array(b.solimp, dtype=float)
    spec.add_pair(
        geomname1=a.name,
        geomname2=b.name,
        condim=int(condim),
        friction=[fr[0], fr[0], fr[1], fr[2], fr[2]],
        solref=solref.tolist(),
        solimp=solimp.tolist(),
        margin=max(a.margin, b.margin),
        gap=max(a.gap, b.gap),
    )


def _explicit_contact_pairs(spec: mujoco.MjSpec) -> None:
    """Replace contype/conaffinity filtering by the explicit list of pairs that can touch.

    Only these can touch (the same set the bitmasks allowed): robot tyres/skids (group 4) with the
    ground geoms (group 0), and the robot's collision geoms (group 3) with every obstacle, static or
    moving (group 1). Vehicle vs trailer stays contact-free as before (the trailer is the vehicle's
    child body, so MuJoCo's parent filter already excluded it; jackknife is the hitch stop, see
    twin/collision.py). With every bitmask zero MuJoCo skips its broadphase/midphase, most of
    ``mj_collision``'s cost on these models (README.md, "Performance" under the twin).
    Pair friction is a pair parameter: ``apply_friction`` writes ``pair_friction`` at run time.
    """
    ground = [g for g in spec.geoms if g.group == tn.GROUP_GROUND and (g.contype or g.conaffinity)]
    tyres = [g for g in spec.geoms if g.group == tn.GROUP_ROBOT_GROUND_CONTACT]
    bodies = [g for g in spec.geoms if g.group == tn.GROUP_ROBOT_COLLISION]
    obstacles = [g for g in spec.geoms if g.group == tn.GROUP_OBSTACLE]
    for t in tyres:
        for g in ground:
            _mixed_pair(spec, t, g)
    for b in bodies:
        for o in obstacles:
            _mixed_pair(spec, b, o)
    for g in ground + tyres + bodies + obstacles:
        g.contype = 0
        g.conaffinity = 0


def _obstacle_geom_defaults(g: mujoco.MjsGeom) -> None:
    g.group = tn.GROUP_OBSTACLE
    g.contype = tn.BIT_BODY
    g.conaffinity = tn.BIT_BODY
    g.condim = 3
    g.rgba = [0.8, 0.2, 0.2, 1.0]


def _add_static_obstacles(spec: mujoco.MjSpec, obstacles) -> None:
    for i, o in enumerate(obstacles):
        if isinstance(o, CircleObstacle):
            g = spec.worldbody.add_geom(
                name=f"{tn.OBSTACLE}{i}",
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                size=[o.r, o.height_m / 2, 0],
                pos=[o.x, o.y, o.height_m / 2],
            )
        elif isinstance(o, BoxObstacle):
            g = spec.worldbody.add_geom(
                name=f"{tn.OBSTACLE}{i}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[o.length / 2, o.width / 2, o.height_m / 2],
                pos=[o.x, o.y, o.height_m / 2],
                quat=[np.cos(o.yaw / 2), 0, 0, np.sin(o.yaw / 2)],
            )
        else:  # validated in TwinConfig
            raise TypeError(type(o))
        _obstacle_geom_defaults(g)


def _add_dynamic_obstacles(spec: mujoco.MjSpec, dynamic) -> None:
    for i, o in enumerate(dynamic):
        x0, y0 = o.waypoints[0]
        b = spec.worldbody.add_body(name=f"{tn.DYNAMIC}{i}", mocap=True, pos=[x0, y0, o.height_m / 2])
        g = b.add_geom(name=f"{tn.DYNAMIC}{i}", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[o.r, o.height_m / 2, 0])
        _obstacle_geom_defaults(g)
        g.rgba = [0.9, 0.5, 0.1, 1.0]


@dataclass(frozen=True)
class Ids:
    """Ids of everything the twin touches, resolved once by name (twin.names)."""

    base_body: int
    trailer_body: int
    tow_bar_body: int
    root_qpos: int  # qpos address of the vehicle free joint (7 numbers)
    root_dof: int
    hitch_yaw_qpos: int
    hitch_yaw_dof: int
    hitch_qpos: tuple[int, ...]  # yaw, pitch, roll
    steer_qpos: tuple[int, int]
    steer_dof: tuple[int, int]
    rear_wheel_dof: tuple[int, int]
    steer_act: tuple[int, int]
    drive_p_act: tuple[int, int]
    drive_i_act: tuple[int, int]
    lidar_site: int
    imu_site: int
    plate_body: int
    plate_geom: int
    payload_mount_site: int
    ground_geoms: tuple[int, ...]
    ground_contact_geoms: tuple[int, ...]  # robot tyres / skids (group 4)
    ground_contact_pairs: tuple[tuple[int, ...], ...]  # per ground-contact geom: its explicit pairs with the ground
    vehicle_collision_geoms: tuple[int, ...]
    trailer_collision_geoms: tuple[int, ...]
    obstacle_geoms: tuple[int, ...]
    dynamic_mocap: tuple[int, ...]
    vehicle_bodies: tuple[int, ...]
    trailer_bodies: tuple[int, ...]
    swivel_qpos: tuple[int, ...]  # castor swivel joints (trailer joints named swivel_*)
    trailer_wheels: TrailerWheels  # tyres, spin/swivel dofs (twin.castors: load-dependent dry friction)
    trailer_ground_geoms: tuple[int, ...]  # trailer tyres and skids/feet (the static-load supports)
    trailer_tyre_slots: tuple[int, ...]  # index of each trailer tyre in ground_contact_geoms
    sliding_feet: SlidingFeet  # feet whose dry friction is twin.slider's (isotropic Coulomb), none for wheels


def resolve_ids(m: mujoco.MjModel) -> Ids:
    def jq(name: str) -> int:
        return int(m.joint(name).qposadr[0])

    def jd(name: str) -> int:
        return int(m.joint(name).dofadr[0])

    def act(name: str) -> int:
        return int(m.actuator(name).id)

    base = m.body(tn.BASE_BODY).id
    trailer = m.body(tn.TRAILER_BODY).id
    vehicle_bodies, trailer_bodies = [], []
    for b in range(m.nbody):
        name = m.body(b).name
        if name.startswith(tn.VEHICLE):
            vehicle_bodies.append(b)
        elif name.startswith(tn.TRAILER) or name.startswith(tn.PAYLOAD):
            trailer_bodies.append(b)
    vset, tset = set(vehicle_bodies), set(trailer_bodies)
    groups = m.geom_group
    ground = tuple(i for i in range(m.ngeom) if groups[i] == tn.GROUP_GROUND and m.geom_bodyid[i] == 0)
    contact = tuple(i for i in range(m.ngeom) if groups[i] == tn.GROUP_ROBOT_GROUND_CONTACT)
    vcol = tuple(i for i in range(m.ngeom) if groups[i] == tn.GROUP_ROBOT_COLLISION and m.geom_bodyid[i] in vset)
    tcol = tuple(i for i in range(m.ngeom) if groups[i] == tn.GROUP_ROBOT_COLLISION and m.geom_bodyid[i] in tset)
    obst = tuple(i for i in range(m.ngeom) if groups[i] == tn.GROUP_OBSTACLE)
    mocap = tuple(int(m.body_mocapid[m.body(f"{tn.DYNAMIC}{i}").id]) for i in range(m.nmocap))
    wheels = trailer_wheels(m, tuple(trailer_bodies))
    return Ids(
        base_body=base,
        trailer_body=trailer,
        tow_bar_body=m.body(tn.TOW_BAR_BODY).id,
        root_qpos=jq(tn.ROOT_JOINT),
        root_dof=jd(tn.ROOT_JOINT),
        hitch_yaw_qpos=jq(tn.HITCH_YAW_JOINT),
        hitch_yaw_dof=jd(tn.HITCH_YAW_JOINT),
        hitch_qpos=(jq(tn.HITCH_YAW_JOINT), jq(tn.HITCH_PITCH_JOINT), jq(tn.HITCH_ROLL_JOINT)),
        steer_qpos=(jq(tn.STEER_JOINTS[0]), jq(tn.STEER_JOINTS[1])),
        steer_dof=(jd(tn.STEER_JOINTS[0]), jd(tn.STEER_JOINTS[1])),
        rear_wheel_dof=(jd(tn.REAR_WHEEL_JOINTS[0]), jd(tn.REAR_WHEEL_JOINTS[1])),
        steer_act=(act(tn.STEER_ACTUATORS[0]), act(tn.STEER_ACTUATORS[1])),
        drive_p_act=(act(tn.DRIVE_P_ACTUATORS[0]), act(tn.DRIVE_P_ACTUATORS[1])),
        drive_i_act=(act(tn.DRIVE_I_ACTUATORS[0]), act(tn.DRIVE_I_ACTUATORS[1])),
        lidar_site=m.site(tn.LIDAR_SITE).id,
        imu_site=m.site(tn.IMU_SITE).id,
        plate_body=m.body(tn.PLATE_BODY).id,
        plate_geom=m.geom(tn.PLATE_GEOM).id,
        payload_mount_site=m.site(tn.PAYLOAD_MOUNT_SITE).id,
        ground_geoms=ground,
        ground_contact_geoms=contact,
        ground_contact_pairs=tuple(
            tuple(int(p) for p in range(m.npair) if g in (m.pair_geom1[p], m.pair_geom2[p])) for g in contact
        ),
        vehicle_collision_geoms=vcol,
        trailer_collision_geoms=tcol,
        obstacle_geoms=obst,
        dynamic_mocap=mocap,
        vehicle_bodies=tuple(vehicle_bodies),
        trailer_bodies=tuple(trailer_bodies),
        swivel_qpos=tuple(
            int(m.jnt_qposadr[j])
            for j in range(m.njnt)
            if m.joint(j).name.startswith(tn.TRAILER + tn.SWIVEL_JOINT_PREFIX)
        ),
        trailer_wheels=wheels,
        trailer_ground_geoms=tuple(g for g in contact if m.geom_bodyid[g] in tset),
        trailer_tyre_slots=tuple(contact.index(g) for g in wheels.tyre_geoms),
        sliding_feet=sliding_feet(m),
    )


# ---------------------------------------------------------------- parametric variation

PLATE_RADIUS_M = 0.15  # cast-iron barbell plate (10-20 kg plates are ~0.3 m across at the hub stack)
PLATE_DENSITY_KG_M3 = 7200.0  # cast iron


PAYLOAD_MAX_HEIGHT_M = 0.5  # highest plate-stack base above the mount (a shelf or a crate on the deck)


def deck_half_extent_m(m: mujoco.MjModel) -> tuple[float, float]:
    """Half length and half width of the trailer's footprint (where a payload can be placed)."""
    size = m.geom(tn.TRAILER_FOOTPRINT_GEOM).size
    return float(size[0]), float(size[1])


def check_payload_position(m: mujoco.MjModel, position_m: tuple[float, float, float]) -> None:
    """TwinConfigError (one line) unless the plate stack's centre lies on the deck, at a sane height."""
    hx, hy = deck_half_extent_m(m)
    x, y, z = (float(v) for v in position_m)
    if abs(x) > hx + 1e-9 or abs(y) > hy + 1e-9:
        raise TwinConfigError(
            f"payload_position_m ({x:g}, {y:g}) m is off the deck: |x| <= {hx:g} m and "
            f"|y| <= {hy:g} m from the payload mount (footprint centre)"
        )
    if not 0.0 <= z <= PAYLOAD_MAX_HEIGHT_M:
        raise TwinConfigError(
            f"payload_position_m height {z:g} m must be in [0, {PAYLOAD_MAX_HEIGHT_M:g}] m above the mount"
        )


def apply_payload(
    m: mujoco.MjModel, ids: Ids, payload_kg: float, position_m: Sequence[float] = (0.0, 0.0, 0.0)
) -> np.ndarray:
    """Write the barbell-plate stack (mass, inertia, thickness, position) into the compiled model.

    ``position_m = (x, y, z)``: the stack's centre on the deck relative to the trailer's
    ``payload_mount`` site (x towards the hitch, y left, in the trailer frame) and the height of the stack's
    base above the mount (0: lying on the deck; a 2-tuple (x, y) means z = 0). Returns the trailer wheels'
    static loads (N)."""
    xyz = [*(float(v) for v in position_m), 0.0, 0.0, 0.0]
    pos_m = (xyz[0], xyz[1], xyz[2])
    check_payload_position(m, pos_m)
    r = PLATE_RADIUS_M
    h = max(payload_kg / (PLATE_DENSITY_KG_M3 * np.pi * r * r), 0.002)  # stack thickness
    m.body_mass[ids.plate_body] = payload_kg
    izz = 0.5 * payload_kg * r * r
    ixx = payload_kg * (3 * r * r + h * h) / 12.0
    m.body_inertia[ids.plate_body] = (ixx, ixx, izz)
    m.body_ipos[ids.plate_body] = (0.0, 0.0, h / 2)
    m.body_pos[ids.plate_body] = m.site_pos[ids.payload_mount_site] + np.array(pos_m)
    m.geom_size[ids.plate_geom] = (r, h / 2, 0.0)
    m.geom_pos[ids.plate_geom] = (0.0, 0.0, h / 2)
    m.geom_rgba[ids.plate_geom, 3] = 1.0 if payload_kg > 0 else 0.0
    apply_payload_gap(m, ids.plate_body, r, deck_half_extent_m(m))  # a sliding payload's friction (twin.gap)
    # castor swivel / rolling dry friction start from each wheel's static load (twin.castors)
    return apply_castor_friction(m, ids.trailer_wheels, ids.root_qpos, float(m.geom(tn.TYRE_GEOM).size[0]))


def static_loads_n(m: mujoco.MjModel, ids: Ids) -> dict[str, float]:
    """Vertical support forces (N) with the rig at rest on a flat floor: each trailer wheel or foot (its
    geom name without the prefix) and ``"hitch"`` (the vertical force the vehicle's hitch gives the tow bar)."""
    d = settle_at_rest(m, ids.root_qpos, float(m.geom(tn.TYRE_GEOM).size[0]))
    loads = contact_normal_forces_n(m, d, ids.trailer_ground_geoms)
    out = {
        m.geom(g).name.removeprefix(tn.TRAILER): float(f) for g, f in zip(ids.trailer_ground_geoms, loads, strict=False)
    }
    out["hitch"] = float(d.cfrc_int[ids.tow_bar_body, 5])  # world z force from the parent (the vehicle) on the bar
    return out


def skid_friction_scale(m: mujoco.MjModel) -> float:
    """Sliding trailers (storage box) carry a material factor on the floor friction; wheels 1."""
    return tn.numeric(m, tn.NUM_SKID_FRICTION_SCALE, 1.0)


def ground_contact_friction(m: mujoco.MjModel, ids: Ids, floor_friction: float) -> np.ndarray:
    """Sliding friction of each robot ground-contact geom for a floor friction coefficient."""
    out = np.full(len(ids.ground_contact_geoms), floor_friction)
    scale = skid_friction_scale(m)
    for k, g in enumerate(ids.ground_contact_geoms):
        if m.geom(g).name.startswith(tn.TRAILER + tn.SKID_GEOM_PREFIX):  # skids, not tyres
            out[k] *= scale
    return out


def ground_friction_index(ids: Ids) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(tyre/skid geom ids, their explicit pairs' ids, the geom slot each pair belongs to): the index arrays
    that let :func:`set_ground_contact_friction` write every coefficient in two array assignments."""
    geoms = np.array(ids.ground_contact_geoms, dtype=np.int64)
    pairs = np.array([p for ps in ids.ground_contact_pairs for p in ps], dtype=np.int64)
    owner = np.array([k for k, ps in enumerate(ids.ground_contact_pairs) for _ in ps], dtype=np.int64)
    return geoms, pairs, owner


def set_ground_contact_friction(
    m: mujoco.MjModel,
    ids: Ids,
    mu: np.ndarray,
    index: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> None:
    """Sliding friction of each tyre/skid geom (and of its explicit pairs with the ground, whose
    two tangential coefficients are what the contacts use). ``index``: :func:`ground_friction_index`
    of ``ids``, precomputed by callers that write every control step."""
    geoms, pairs, owner = ground_friction_index(ids) if index is None else index
    mu = np.asarray(mu, dtype=float)
    m.geom_friction[geoms, 0] = mu
    m.pair_friction[pairs, :2] = mu[owner, None]


def apply_friction(m: mujoco.MjModel, ids: Ids, floor_friction: float) -> None:
    """Floor friction: tyre/skid geoms have contact priority 2, so their coefficient is the contact's."""
    for g in ids.ground_geoms:
        m.geom_friction[g, 0] = floor_friction
    set_ground_contact_friction(m, ids, ground_contact_friction(m, ids, floor_friction))


def compile_model(cfg: TwinConfig) -> tuple[mujoco.MjModel, Ids]:
    spec = build_spec(cfg)
    m = spec.compile()
    ids = resolve_ids(m)
    apply_payload(m, ids, cfg.payload_kg, cfg.payload_position_m)
    apply_friction(m, ids, cfg.friction)
    if cfg.terrain == "bumpy":
        write_bumpy_terrain(m, cfg.seed)
    return m, ids
