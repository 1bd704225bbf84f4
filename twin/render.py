"""``python -m twin render NAME --out FILE.png``: a lit picture of the vehicle towing the trailer, headless.

The picture is drawn off screen in an EGL context (a GPU's or Mesa's software one), or OSMesa when
``MUJOCO_GL=osmesa`` asks for it; nothing needs a display. The rig is settled at rest on the flat floor with
the hitch turned a little so that the trailer's side shows; the camera looks at it from behind and above.
Visual geoms (group 2) and the wheels' contact spheres (group 4) are drawn; collision boxes are not.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ttutil.atomic import temp_path_beside
from twin import names as tn
from twin.castors import settle_at_rest
from twin.compose import compile_model
from twin.config import TwinConfig
from twin.errors import TwinConfigError

BACKENDS = ("egl", "osmesa")
HITCH_SHOWN_RAD = 0.35  # the trailer turned out of line, so its side and the tow bar show
CAMERA_AZIMUTH_DEG = 40.0  # looking forward and to the left: from behind the trailer, on its right
CAMERA_ELEVATION_DEG = -30.0


class NoHeadlessGL(TwinConfigError):
    """No off-screen OpenGL context could be made."""


def _gl_context(width: int, height: int):
    """An off-screen GL context of the backend ``MUJOCO_GL`` names (egl or osmesa), EGL by default."""
    want = os.environ.get("MUJOCO_GL", "").lower()
    backend = want if want in BACKENDS else "egl"
    try:
        if backend == "osmesa":
            from mujoco.osmesa import GLContext
        else:
            from mujoco.egl import GLContext
        ctx = GLContext(width, height)
        ctx.make_current()
    except Exception as exc:  # ImportError, OSError, RuntimeError, PyOpenGL's errors: all mean "no context"
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        hint = (
            "install Mesa's EGL (apt-get install libegl1 libgl1-mesa-dri) or OSMesa (libosmesa6, then MUJOCO_GL=osmesa)"
        )
        raise NoHeadlessGL(f"no headless OpenGL ({backend}: {reason}); {hint}") from None
    return ctx


def render_png(
    trailer: str,
    out: Path,
    *,
    payload_kg: float = 0.0,
    width: int = 1280,
    height: int = 720,
) -> Path:
    """Render and write ``out`` (PNG, written beside it and renamed into place); returns ``out``."""
    import mujoco
    from matplotlib.image import imsave

    out = Path(out)
    if out.suffix.lower() != ".png":
        raise TwinConfigError(f"--out {out}: must end in .png")
    if not out.parent.is_dir():
        raise TwinConfigError(f"--out {out}: folder {out.parent} does not exist")
    m, ids = compile_model(TwinConfig(trailer=trailer, payload_kg=payload_kg, lidar=False))
    d = settle_at_rest(m, ids.root_qpos, float(m.geom(tn.TYRE_GEOM).size[0]))
    d.qpos[ids.root_qpos : ids.root_qpos + 2] = 0.0  # settled far off; back to the origin, where the floor is drawn
    d.qpos[ids.hitch_yaw_qpos] = HITCH_SHOWN_RAD
    mujoco.mj_forward(m, d)
    m.vis.global_.offwidth, m.vis.global_.offheight = max(width, 1), max(height, 1)

    ctx = _gl_context(width, height)
    try:
        con = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
        scene = mujoco.MjvScene(m, maxgeom=2000)
        opt = mujoco.MjvOption()
        opt.geomgroup[:] = 0
        for g in (tn.GROUP_GROUND, tn.GROUP_OBSTACLE, tn.GROUP_ROBOT_VISUAL, tn.GROUP_ROBOT_GROUND_CONTACT):
            opt.geomgroup[g] = 1
        opt.sitegroup[:] = 0
        cam = _camera(m, d, ids)
        mujoco.mjv_updateScene(m, d, opt, mujoco.MjvPerturb(), cam, mujoco.mjtCatBit.mjCAT_ALL, scene)
        viewport = mujoco.MjrRect(0, 0, width, height)
        mujoco.mjr_render(viewport, scene, con)
        rgb = np.zeros((height, width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, viewport, con)
        con.free()
    finally:
        ctx.free()
    if not rgb.any():
        raise NoHeadlessGL("headless OpenGL drew nothing (an all-black picture); no PNG written")
    tmp = temp_path_beside(out)
    try:
        imsave(tmp, np.flipud(rgb), format="png")
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
    return out


def _camera(m, d, ids):
    """A free camera behind and above the rig, aimed at the middle of vehicle and trailer, far enough back for
    both (the span between the vehicle's front and the trailer's rear)."""
    import mujoco

    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    front = d.geom_xpos[ids.vehicle_collision_geoms[0]]
    rear = d.geom_xpos[m.geom(tn.TRAILER_FOOTPRINT_GEOM).id]
    span = float(np.linalg.norm(front[:2] - rear[:2])) + float(m.geom(tn.TRAILER_FOOTPRINT_GEOM).size[0]) + 0.5
    cam.lookat[:] = 0.5 * (front + rear)
    cam.lookat[2] = 0.15
    cam.distance = max(2.5, 1.1 * span + 1.0)
    cam.azimuth = CAMERA_AZIMUTH_DEG
    cam.elevation = CAMERA_ELEVATION_DEG
    return cam
