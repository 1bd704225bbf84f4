"""Rerun 0.41 recorder: a run as a ``.rrd`` file (or a live viewer) with a blueprint laid out in code.

Layout (:func:`blueprint`): the top-down map (framed on the course: start, goal, obstacles and the
walkers' paths plus a margin, not forced square; on top for a long course, on the left otherwise)
with a colour legend under it, and one time-series panel per signal, each on an axis of its own
scale: trailer yaw rate (measured, one-step prediction) [rad/s], the residual switch s_e (0/1),
hitch angle [rad] (within the mechanical limit), MPC solve time [ms], speed [m/s] and steering
[rad] (command and measured), three abreast in two rows; on close the layout is written again with each axis fitted
to the run's data (:func:`fitted_range`). The timeline is ``sim_time`` (duration, seconds since the run start).
Entity paths are the constants below (documented in docs/recording.md).

Map layers, each in its own colour and labelled on the map (:data:`LAYER_STYLE`): occupancy, LiDAR
points, perceived obstacle circles, TRUE obstacles from the twin (static ones from the run info's
``scene``, moving ones per tick from the ``ground_truth`` hook), planned path, MPC horizon of the
vehicle and of the trailer, vehicle and trailer footprints with heading arrows, their travelled
traces, start and goal (with its tolerance circle and heading).

The map lives under ``/world/map``, which carries a static mirror ``diag(1, -1, 1)`` so that map +y
points up on screen (Rerun's 2D views are y-down).
"""

from __future__ import annotations

import math
import os
import uuid
from pathlib import Path

import numpy as np

from datagen.mcap_export import grid_fingerprint
from nav.io.types import Command, GroundTruth, Observation, PlanInfo, Scan
from nav.recording.scene import circle_outline, obstacle_outlines, scene_extent
from ttutil.atomic import AtomicWriterMixin, temp_path_beside
from ttutil.outpath import replace_into_place
from twin import geometry as G
from twin.params import SystemParams
from twin.state import IDELTA, IOMEGA, IPSI, IV, IX, IY, IZETA, STATE_DIM

TIMELINE = "sim_time"
APPLICATION_ID = "trailer_twin"

# Entity paths ---------------------------------------------------------------------------------
WORLD = "world"
MAP = "world/map"
OCCUPANCY = "world/map/occupancy"  # Points2D, one per occupied cell (planner grid, or LiDAR hits)
OBSTACLES = "world/map/obstacles"  # Ellipses2D circles the MPC avoided
VEHICLE = "world/map/vehicle"  # LineStrips2D closed footprint
TRAILER = "world/map/trailer"  # LineStrips2D closed footprint
TOW_BAR = "world/map/tow_bar"  # LineStrips2D rear axle -> hitch -> trailer point
TRACE = "world/map/trace"  # LineStrips2D travelled rear-axle and trailer paths
LIDAR = "world/map/lidar"  # Points2D of the sweep, in map
REF_PATH = "world/map/reference_path"  # LineStrips2D
HORIZON = "world/map/mpc_horizon"  # LineStrips2D rear axle and trailer over the horizon
HEADING = "world/map/heading"  # Arrows2D vehicle (psi) and trailer (zeta) heading
GOAL = "world/map/goal"  # goal trailer pose: point, tolerance circle, heading arrow (static)
START = "world/map/start"  # start pose (static)
TRUE_STATIC = "world/map/truth/static"  # LineStrips2D true static obstacle outlines (scene, static)
TRUE_MOVING = "world/map/truth/moving"  # Ellipses2D true moving obstacles (ground truth per tick)
TRUE_MOVING_VELOCITY = "world/map/truth/moving/velocity"  # Arrows2D: each walker's next second
GRID = "world/map/grid"  # LineStrips2D 1 m grid over the course (static)
LEGEND = "legend"  # swatches: one sample line / dot per map layer in its colour, labelled
YAW_RATE = "plots/yaw_rate"
YAW_MEASURED = "plots/yaw_rate/measured"
YAW_PREDICTED = "plots/yaw_rate/predicted"  # one-step MPC prediction, drawn at the time it predicts
YAW_SE = "plots/yaw_rate/s_e"  # residual switch of eq. 8 (0 or 1)
INPUTS = "plots/inputs"
V_CMD, V_MEAS = "plots/inputs/v_cmd", "plots/inputs/v_meas"
DELTA_CMD, DELTA_MEAS = "plots/inputs/delta_cmd", "plots/inputs/delta_meas"
HITCH = "plots/hitch/theta"
SOLVE_MS = "plots/mpc/solve_ms"

# Entities logged only when there is something to draw (a scene in the run info, a twin's truth);
# the legend lives under LEGEND/<layer> (LAYER_STYLE).
SCENE_PATHS: tuple[str, ...] = (GOAL, START, TRUE_STATIC, TRUE_MOVING, TRUE_MOVING_VELOCITY, GRID)
ENTITY_PATHS: tuple[str, ...] = (
    MAP,
    OCCUPANCY,
    OBSTACLES,
    VEHICLE,
    TRAILER,
    TOW_BAR,
    TRACE,
    LIDAR,
    REF_PATH,
    HORIZON,
    HEADING,
    YAW_MEASURED,
    YAW_PREDICTED,
    YAW_SE,
    V_CMD,
    V_MEAS,
    DELTA_CMD,
    DELTA_MEAS,
    HITCH,
    SOLVE_MS,
    *SCENE_PATHS,
)

RGB = tuple[int, int, int]
# Map layers: (legend text, colour, swatch kind). One colour per layer, none reused: the footprints,
# their traces and the MPC horizon of each body differ; LiDAR hits, perceived circles and the true
# obstacles differ. Lines and points are sized in UI points (rr.Radius.ui_points), so they read at
# any zoom; occupancy cells are sized in metres (one cell each).
LAYER_STYLE: dict[str, tuple[str, RGB]] = {
    "vehicle": ("vehicle (thick = front)", (31, 80, 200)),
    "trailer": ("trailer (thick = front)", (230, 110, 0)),
    "horizon_vehicle": ("MPC horizon: vehicle", (0, 185, 205)),
    "horizon_trailer": ("MPC horizon: trailer", (220, 0, 160)),
    "ref_path": ("planned path (hybrid A*)", (30, 160, 60)),
    "trace_vehicle": ("driven: vehicle", (150, 175, 235)),
    "trace_trailer": ("driven: trailer", (245, 195, 140)),
    "lidar": ("LiDAR hits", (235, 40, 40)),
    "obstacles": ("perceived circles (MPC)", (130, 60, 200)),
    "truth": ("TRUE obstacles (twin)", (15, 15, 15)),
    "walkers": ("TRUE walkers + 1 s of motion", (150, 80, 10)),
    "occupancy": ("occupancy map", (195, 195, 195)),
    "goal": ("goal + tolerance", (205, 165, 0)),
    "grid": ("grid 1 m (darker: 5 m)", (215, 218, 222)),
}
_POINT_LAYERS = ("lidar", "occupancy")  # drawn as dots in the legend, the rest as line samples
LABEL_RGB: RGB = (30, 30, 30)  # map labels: Rerun draws a label on its colour, so a dark one reads
LINE_UI = 1.6  # line half-width [UI points] of footprints, horizon, path, obstacles
THIN_UI = 1.0  # traces, tow bar
FRONT_UI = 3.5  # the front edge of a footprint (heading marker, with the arrow)

_SERIES_STYLE: dict[str, tuple[str, RGB]] = {
    YAW_MEASURED: ("omega_zeta measured [rad/s]", (31, 119, 180)),
    YAW_PREDICTED: ("omega_zeta predicted, 1 step [rad/s]", (255, 127, 14)),
    YAW_SE: ("s_e (1 = residual on)", (44, 160, 44)),
    V_CMD: ("v command [m/s]", (214, 39, 40)),
    V_MEAS: ("v measured [m/s]", (148, 103, 189)),
    DELTA_CMD: ("delta command [rad]", (140, 86, 75)),
    DELTA_MEAS: ("delta measured [rad]", (227, 119, 194)),
    HITCH: ("theta measured [rad]", (90, 90, 90)),
    SOLVE_MS: ("MPC solve [ms]", (188, 189, 34)),
}


_CELL_W, _CELL_H = 12.0, 2.0  # legend cell in the legend view's units (a wide strip under the map)


def is_wide(bounds: tuple[float, float, float, float] | None) -> bool:
    """A course more than twice as long as wide: map across the top, plots in a grid below."""
    return bounds is not None and (bounds[1] - bounds[0]) > 2.0 * (bounds[3] - bounds[2])


def legend_columns(bounds: tuple[float, float, float, float] | None) -> int:
    """3 columns under a map beside the plots, 6 (two rows) in the full-width strip of a wide layout."""
    return 6 if is_wide(bounds) else 3


def legend_layout(columns: int = 3) -> dict[str, tuple[float, float]]:
    """Centre of each layer's swatch in the legend view (view space, y down): a short line (or dots)
    in the layer's colour with its name printed under it."""
    rows = math.ceil(len(LAYER_STYLE) / columns)
    return {k: (_CELL_W * (i // rows + 0.5), _CELL_H * (i % rows)) for i, k in enumerate(LAYER_STYLE)}


def legend_bounds(columns: int = 3) -> tuple[list[float], list[float]]:
    rows = math.ceil(len(LAYER_STYLE) / columns)
    return [0.0, _CELL_W * columns], [-0.6, _CELL_H * rows - 0.2]


def map_bounds(
    run_info: dict | None, params: SystemParams | None = None, margin_m: float | None = None
) -> tuple[float, float, float, float] | None:
    """``(x_min, x_max, y_min, y_max)`` the map view frames: the run info's scene (start, goal,
    obstacles, walker paths) plus a margin of 1 m + the train behind the rear axle (so the whole train
    is in view at the start and at the goal); None without a scene (the view then fits the data)."""
    scene = (run_info or {}).get("scene")
    if not scene:
        return None
    if margin_m is None:
        train = 0.0 if params is None else params.l_fh_m + params.l_hr_m + 0.5 * params.trailer_length_m
        margin_m = 1.0 + train
    return scene_extent(scene, margin_m)


def axis_ranges(params: SystemParams) -> dict[str, tuple[float, float]]:
    """The time-series panels' y ranges from the robot's limits: the data's bound below, plus 45 %
    headroom above for a two-series panel's legend (so it never covers a curve)."""
    top = 1.45
    steer, v = float(params.max_steer_rad), float(params.max_speed_m_s)
    yaw = v * math.tan(steer) / float(params.wheelbase_m)  # the vehicle's top yaw rate bounds the trailer's
    hitch = float(params.hitch_limit_rad)
    return {
        "yaw_rate": (-1.05 * yaw, top * yaw),
        "hitch": (-1.05 * hitch, 1.05 * hitch),
        "speed": (-0.3 * v, top * v),
        "steering": (-1.05 * steer, top * steer),
    }


_PANEL_SERIES: dict[str, tuple[str, ...]] = {  # axis_ranges key -> the series drawn on that panel
    "yaw_rate": (YAW_MEASURED, YAW_PREDICTED),
    "speed": (V_CMD, V_MEAS),
    "steering": (DELTA_CMD, DELTA_MEAS),
    "solve_ms": (SOLVE_MS,),
}


def fitted_range(lo: float, hi: float, legend: bool) -> tuple[float, float]:
    """A y range over [lo, hi] rounded out to the power of ten below the span (so the axis, which
    labels such multiples, labels several values); with ``legend``, 30 % more above the data, where
    the legend sits."""
    if not float(hi) - float(lo) > 1e-9:  # a constant: one unit either side
        return float(lo) - 1.0, float(hi) + 1.0 + (1.0 if legend else 0.0)
    span = float(hi) - float(lo)
    step = 10.0 ** math.floor(math.log10(span))
    r0, r1 = math.floor(lo / step + 1e-9) * step, math.ceil(hi / step - 1e-9) * step
    r0, r1 = (r0 - step if r0 > lo else r0), (r1 + step if r1 < hi else r1)  # rounding of k * step
    if r1 - r0 < 2 * step - 1e-9:
        r0, r1 = r0 - step, r1 + step
    if legend:
        r1 += math.ceil(0.3 * (r1 - r0) / step - 1e-9) * step
    return r0, r1


def blueprint(
    bounds: tuple[float, float, float, float] | None = None,
    hitch_limit_rad: float | None = None,
    limits: dict[str, tuple[float, float]] | None = None,
):
    """The default layout (see the module docstring). ``bounds``: the map's frame in world metres
    (:func:`map_bounds`); ``limits``: fixed y ranges of the time-series panels (:func:`axis_ranges`);
    ``hitch_limit_rad`` alone fixes the hitch panel's axis at the mechanical limit."""
    import rerun.blueprint as rrb

    vb = None
    if bounds is not None:
        x0, x1, y0, y1 = bounds
        # the view's space is /world; /world/map mirrors y (map +y up), so world y maps to -y here
        vb = rrb.VisualBounds2D(x_range=[x0, x1], y_range=[-y1, -y0])
    map_view = rrb.Spatial2DView(
        origin=f"/{WORLD}", name="map (top-down, x right, y up, metres)", visual_bounds=vb, background=[252, 252, 252]
    )
    lx, ly = legend_bounds(legend_columns(bounds))
    legend = rrb.Spatial2DView(
        origin=f"/{LEGEND}",
        name="map legend",
        background=[252, 252, 252],
        visual_bounds=rrb.VisualBounds2D(x_range=lx, y_range=ly),
    )

    def plot(name: str, paths: list[str], y_range=None) -> rrb.TimeSeriesView:
        # one series: its name is the panel's title, no legend; several: a legend in the top right
        # corner over the headroom the axis range leaves above the data (axis_range)
        axis = rrb.ScalarAxis(range=y_range, zoom_lock=False) if y_range is not None else None
        legend = rrb.PlotLegend(corner="RightTop", visible=len(paths) > 1)
        return rrb.TimeSeriesView(
            origin="/plots", contents=[f"/{p}" for p in paths], name=name, axis_y=axis, plot_legend=legend
        )

    lim = dict(limits or {})
    if hitch_limit_rad is not None and "hitch" not in lim:
        lim["hitch"] = (-1.05 * hitch_limit_rad, 1.05 * hitch_limit_rad)
    plots = [
        plot("trailer yaw rate omega_zeta [rad/s]", [YAW_MEASURED, YAW_PREDICTED], lim.get("yaw_rate")),
        plot("residual switch s_e (eq. 8), 0/1", [YAW_SE], (-0.1, 1.1)),
        plot("hitch angle theta [rad] (axis: mechanical limit)", [HITCH], lim.get("hitch")),
        plot("MPC solve time [ms]", [SOLVE_MS], lim.get("solve_ms")),
        plot("speed v [m/s]", [V_CMD, V_MEAS], lim.get("speed")),
        plot("steering delta [rad]", [DELTA_CMD, DELTA_MEAS], lim.get("steering")),
    ]
    root: rrb.Container
    if is_wide(bounds):  # a long course: map across the top, the six panels in a 3 x 2 grid below
        root = rrb.Vertical(map_view, legend, rrb.Grid(*plots, grid_columns=3), row_shares=[5, 1.5, 4])
    else:
        # the six panels three abreast in two rows: each tall enough for its axis to label several values
        root = rrb.Horizontal(
            rrb.Vertical(map_view, legend, row_shares=[5, 2]), rrb.Grid(*plots, grid_columns=3), column_shares=[2, 3]
        )
    # "following": a live viewer follows the robot; an opened file shows the run's end (scrub back)
    return rrb.Blueprint(
        root, rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state="following"), collapse_panels=True
    )


class RerunRecorder(AtomicWriterMixin):
    """:class:`nav.io.types.Recorder` writing a Rerun recording.

    ``RerunRecorder("run.rrd", params)`` saves to a file (atomically: a temporary file renamed on
    :meth:`close`); ``RerunRecorder(None, params, spawn=True)`` streams to a spawned viewer.
    """

    def __init__(
        self,
        path_rrd: str | os.PathLike | None,
        params: SystemParams,
        *,
        spawn: bool = False,
        recording_id: str | None = None,
        map_resolution_m: float = 0.1,
        trace_every: int = 10,
        occupancy_period_s: float = 1.0,
        run_info: dict | None = None,
    ) -> None:
        """``run_info``: the run's info (nav.loop.runner's ``meta``); its ``scene``
        (:func:`nav.recording.scene.scene_info`) frames the map and draws start, goal and the true
        static obstacles."""
        import rerun as rr

        if path_rrd is None and not spawn:
            raise ValueError("RerunRecorder needs a .rrd path or spawn=True")
        self.rr = rr
        self.params = params
        self.path = Path(path_rrd) if path_rrd is not None else None
        self.map_resolution_m = float(map_resolution_m)
        self.trace_every = int(trace_every)  # ticks between re-logs of the travelled trace
        self.occupancy_period_s = float(occupancy_period_s)  # sim seconds between LiDAR-map re-logs
        self.scene = dict((run_info or {}).get("scene") or {})
        self.bounds = map_bounds(run_info, params)
        bp = blueprint(self.bounds, float(params.hitch_limit_rad), axis_ranges(params))
        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or str(uuid.uuid4()))
        self.tmp_path: Path | None = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.tmp_path = temp_path_beside(self.path)
            self.rec.save(self.tmp_path, default_blueprint=bp)
        if spawn:
            self.rec.spawn(default_blueprint=bp)
        self._last_truth_t_s: float | None = None
        self._last_walkers: np.ndarray | None = None  # (x, y, r) rows at the last truth tick
        self._extent: dict[str, tuple[float, float]] = {}  # series path -> (min, max) logged
        self._closed = False
        self._trace_vehicle: list[tuple[float, float]] = []
        self._trace_trailer: list[tuple[float, float]] = []
        self._n_obs = 0
        self._hits: set[tuple[int, int]] = set()
        self._hits_logged = 0
        self._hits_logged_t_s = -math.inf
        self._grid_id: int | None = None
        self._log_static()

    # ---- helpers ------------------------------------------------------------------------------

    def _t(self, t_s: float) -> None:
        self.rec.set_time(TIMELINE, duration=float(t_s))

    def _scalar(self, path: str, value: float) -> None:
        v = float(value)
        if math.isfinite(v):
            self.rec.log(path, self.rr.Scalars(v))
            lo, hi = self._extent.get(path, (v, v))
            self._extent[path] = (min(lo, v), max(hi, v))

    def fitted_limits(self) -> dict[str, tuple[float, float]]:
        """Each time-series panel's y range fitted to what was logged (:func:`fitted_range`); the
        robot's limits (:func:`axis_ranges`) where nothing was."""
        lim = axis_ranges(self.params)
        for key, paths in _PANEL_SERIES.items():
            seen = [self._extent[p] for p in paths if p in self._extent]
            if seen:
                lim[key] = fitted_range(min(a for a, _ in seen), max(b for _, b in seen), legend=len(paths) > 1)
        return lim

    def _log_static(self) -> None:
        rr = self.rr
        self.rec.log(MAP, rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)  # map +y up on screen
        for path, (name, rgb) in _SERIES_STYLE.items():
            width = 1.0 if path == YAW_PREDICTED else 2.0  # the prediction over the measurement
            self.rec.log(path, rr.SeriesLines(names=name, colors=[rgb], widths=width), static=True)
        self._log_legend()
        if self.scene:
            self._log_scene()

    def _log_legend(self) -> None:
        """One swatch per map layer (a short line, or dots), in its colour, labelled with what it is."""
        rr, ui = self.rr, self.rr.Radius.ui_points
        for key, (x, y) in legend_layout(legend_columns(self.bounds)).items():
            name, rgb = LAYER_STYLE[key]
            path = f"{LEGEND}/{key}"
            if key in _POINT_LAYERS:
                dots = [[x + dx, y] for dx in np.linspace(-1.5, 1.5, 7)]
                self.rec.log(path, rr.Points2D(dots, colors=[rgb], radii=ui(3.0)), static=True)
            else:
                self.rec.log(
                    path, rr.LineStrips2D([[[x - 1.5, y], [x + 1.5, y]]], colors=[rgb], radii=ui(3.0)), static=True
                )
            # the name, printed centred under the swatch (Rerun draws a point's label below it)
            self.rec.log(
                f"{path}/name",
                rr.Points2D([[x, y + 0.3]], radii=0.0, colors=[(30, 30, 30)], labels=[name], show_labels=True),
                static=True,
            )

    def _log_scene(self) -> None:
        """Start, goal and the true static obstacles (static: they hold for the whole run)."""
        rr, sc, ui = self.rr, self.scene, self.rr.Radius.ui_points
        g, s = sc["goal"], sc["start"]
        rgb = LAYER_STYLE["goal"][1]
        tol = float(g.get("tolerance_m", 0.0))
        self.rec.log(
            GOAL,
            rr.LineStrips2D([circle_outline(g["x"], g["y"], tol)], colors=[rgb], radii=ui(LINE_UI), draw_order=40.0),
            static=True,
        )
        self.rec.log(
            f"{GOAL}/name",
            rr.Points2D(
                [[g["x"], g["y"] - tol - 0.2]], radii=0.0, colors=[LABEL_RGB], labels=["goal"], show_labels=True
            ),
            static=True,
        )
        self.rec.log(
            f"{GOAL}/heading",
            rr.Arrows2D(
                origins=[[g["x"], g["y"]]],
                vectors=[[math.cos(g["yaw"]), math.sin(g["yaw"])]],
                colors=[rgb],
                radii=ui(LINE_UI),
                draw_order=40.0,
            ),
            static=True,
        )
        self.rec.log(
            START,
            rr.Points2D(
                [[s["x"], s["y"]]],
                radii=ui(3.0),
                colors=[LABEL_RGB],
                labels=["start"],
                show_labels=True,
                draw_order=5.0,
            ),
            static=True,
        )
        self._log_grid()
        outlines = obstacle_outlines(sc)
        if outlines:
            self.rec.log(
                TRUE_STATIC,
                rr.LineStrips2D(outlines, colors=[LAYER_STYLE["truth"][1]], radii=ui(LINE_UI), draw_order=30.0),
                static=True,
            )

    def _log_grid(self) -> None:
        """A 1 m grid over the map's frame (every fifth line darker): the scale of the map."""
        if self.bounds is None:
            return
        x0, x1, y0, y1 = self.bounds
        fine: list[list[list[float]]] = []
        coarse: list[list[list[float]]] = []
        for x in range(math.floor(x0), math.ceil(x1) + 1):
            (coarse if x % 5 == 0 else fine).append([[x, y0], [x, y1]])
        for y in range(math.floor(y0), math.ceil(y1) + 1):
            (coarse if y % 5 == 0 else fine).append([[x0, y], [x1, y]])
        rgb = LAYER_STYLE["grid"][1]
        dark = tuple(int(0.8 * c) for c in rgb)
        ui = self.rr.Radius.ui_points
        self.rec.log(GRID, self.rr.LineStrips2D(fine, colors=[rgb], radii=ui(0.5), draw_order=0.5), static=True)
        self.rec.log(
            f"{GRID}/5m", self.rr.LineStrips2D(coarse, colors=[dark], radii=ui(0.8), draw_order=0.6), static=True
        )

    # ---- Recorder protocol ----------------------------------------------------------------------

    def observation(self, obs: Observation) -> None:
        rr, p = self.rr, self.params
        s = np.asarray(obs.state, dtype=float)
        self._t(obs.t_s)
        ui = rr.Radius.ui_points
        vf, tf = G.vehicle_footprint(s, p), G.trailer_footprint(s, p)
        vrgb, trgb = LAYER_STYLE["vehicle"][1], LAYER_STYLE["trailer"][1]
        # each footprint: the outline, and its front edge (corners 1-2, twin.geometry order) drawn thick
        self.rec.log(
            VEHICLE,
            rr.LineStrips2D(
                [np.vstack([vf, vf[:1]]), vf[1:3]], colors=[vrgb], radii=[ui(LINE_UI), ui(FRONT_UI)], draw_order=60.0
            ),
        )
        self.rec.log(
            TRAILER,
            rr.LineStrips2D(
                [np.vstack([tf, tf[:1]]), tf[1:3]], colors=[trgb], radii=[ui(LINE_UI), ui(FRONT_UI)], draw_order=60.0
            ),
        )
        xh, xr = G.hitch_xy(s, p), G.trailer_xy(s, p)
        self.rec.log(
            TOW_BAR, rr.LineStrips2D([[s[[IX, IY]], xh, xr]], colors=[(90, 90, 90)], radii=ui(THIN_UI), draw_order=59.0)
        )
        # heading markers: an arrow from each footprint's centre along psi / zeta whose head sticks
        # out 0.35 m ahead of the body's front edge
        av, at = 0.5 * float(p.vehicle_length_m) + 0.35, 0.5 * float(p.trailer_length_m) + 0.35
        self.rec.log(
            HEADING,
            rr.Arrows2D(
                origins=[G.vehicle_box_centre(s, p), xr],
                vectors=[av * G.heading(s[IPSI]), at * G.heading(s[IZETA])],
                colors=[vrgb, trgb],
                radii=ui(2.0),
                draw_order=61.0,
            ),
        )
        self._trace_vehicle.append((float(s[IX]), float(s[IY])))
        self._trace_trailer.append((float(xr[0]), float(xr[1])))
        self._n_obs += 1
        if self._n_obs % self.trace_every == 1 or self.trace_every <= 1:
            self._log_trace()
        self._scalar(YAW_MEASURED, s[IOMEGA])
        self._scalar(V_MEAS, obs.input_meas[IV])
        self._scalar(DELTA_MEAS, obs.input_meas[IDELTA])
        self._scalar(HITCH, obs.hitch_angle_rad)
        if obs.scan is not None:
            self.scan(obs.scan)

    def scan(self, scan: Scan) -> None:
        """LiDAR points in map; the hits also build a display occupancy map when no grid comes."""
        rr = self.rr
        r = np.asarray(scan.ranges, dtype=float)
        a = scan.angle_min_rad + scan.angle_increment_rad * np.arange(r.size)
        ok = np.isfinite(r) & (r >= scan.range_min_m) & (r <= scan.range_max_m)
        lx, ly, lyaw = (float(v) for v in scan.lidar_pose)
        pts = np.stack([lx + r[ok] * np.cos(a[ok] + lyaw), ly + r[ok] * np.sin(a[ok] + lyaw)], axis=1)
        self._t(scan.t_s)
        self.rec.log(
            LIDAR, rr.Points2D(pts, radii=rr.Radius.ui_points(2.0), colors=[LAYER_STYLE["lidar"][1]], draw_order=50.0)
        )
        if self._grid_id is None and pts.size:
            cells = np.floor(pts / self.map_resolution_m).astype(np.int64)
            self._hits.update(map(tuple, cells.tolist()))
            due = scan.t_s - self._hits_logged_t_s >= self.occupancy_period_s
            if len(self._hits) > self._hits_logged and due:  # the whole map, at most once a period
                self._log_cells(np.array(sorted(self._hits), dtype=float), self.map_resolution_m, (0.0, 0.0))
                self._hits_logged, self._hits_logged_t_s = len(self._hits), scan.t_s

    def _log_cells(self, cells_ij: np.ndarray, res_m: float, origin_xy) -> None:
        centres = (cells_ij + 0.5) * res_m + np.asarray(origin_xy, dtype=float)
        self.rec.log(
            OCCUPANCY,
            self.rr.Points2D(centres, radii=0.5 * res_m, colors=[LAYER_STYLE["occupancy"][1]], draw_order=1.0),
        )

    def command(self, cmd: Command) -> None:
        self._t(cmd.t_s)
        self._scalar(V_CMD, cmd.v_m_s)
        self._scalar(DELTA_CMD, cmd.delta_rad)

    def plan(self, info: PlanInfo) -> None:
        rr, p = self.rr, self.params
        self._t(info.t_s)
        obs = np.asarray(info.obstacles, dtype=float).reshape(-1, 3)
        obs = obs[obs[:, 2] > 0.0]  # r = 0 rows are padding
        self.rec.log(
            OBSTACLES,
            rr.Ellipses2D(
                centers=obs[:, :2],
                half_sizes=np.repeat(obs[:, 2:3], 2, axis=1),
                colors=[LAYER_STYLE["obstacles"][1]],
                line_radii=rr.Radius.ui_points(LINE_UI),
                draw_order=35.0,
            ),
        )
        ref = np.asarray(info.ref_path, dtype=float)
        if ref.size:
            self.rec.log(
                REF_PATH,
                rr.LineStrips2D(
                    [ref.reshape(len(ref), -1)[:, :2]],
                    colors=[LAYER_STYLE["ref_path"][1]],
                    radii=rr.Radius.ui_points(LINE_UI),
                    draw_order=20.0,
                ),
            )
        hz = np.asarray(info.horizon, dtype=float)
        if hz.size:
            hz = hz.reshape(-1, STATE_DIM)
            strips = [hz[:, [IX, IY]], G.trailer_xy(hz, p)]
            self.rec.log(
                HORIZON,
                rr.LineStrips2D(
                    strips,
                    colors=[LAYER_STYLE["horizon_vehicle"][1], LAYER_STYLE["horizon_trailer"][1]],
                    radii=rr.Radius.ui_points(LINE_UI),
                    draw_order=45.0,
                ),
            )
        self._scalar(YAW_SE, info.s_e)
        self._scalar(SOLVE_MS, info.solve_ms)
        om = np.asarray(info.omega_pred, dtype=float).ravel()
        grid = (info.extra or {}).get("grid")
        if grid is not None and grid_fingerprint(grid) != self._grid_id:
            self._grid_id = grid_fingerprint(grid)
            occ = np.asarray(grid.occupied, dtype=bool)
            iy, ix = np.nonzero(occ)
            self._log_cells(np.stack([ix, iy], axis=1).astype(float), float(grid.resolution_m), grid.origin_xy)
        if om.size:  # omega_pred[0] predicts omega at t + dt: draw it there, against the measurement
            self._t(info.t_s + p.control_dt_s)
            self._scalar(YAW_PREDICTED, om[0])

    def ground_truth(self, gt: GroundTruth) -> None:
        """Optional hook: the twin's moving obstacles where they truly are (ground truth), in their own
        colour, each with an arrow for the next second of its motion (from the last two truth ticks)."""
        mv = np.asarray(getattr(gt, "moving_obstacles", np.zeros((0, 3))), dtype=float).reshape(-1, 3)
        if gt.t_s == self._last_truth_t_s or (not mv.size and self._last_truth_t_s is None):
            return  # the loop may ask for the truth more than once per tick; no walkers: nothing to draw
        dt = gt.t_s - self._last_truth_t_s if self._last_truth_t_s is not None else 0.0
        prev = self._last_walkers
        self._last_truth_t_s, self._last_walkers = gt.t_s, mv
        self._t(gt.t_s)
        rgb, ui = LAYER_STYLE["walkers"][1], self.rr.Radius.ui_points
        self.rec.log(
            TRUE_MOVING,
            self.rr.Ellipses2D(
                centers=mv[:, :2],
                half_sizes=np.repeat(mv[:, 2:3], 2, axis=1),
                colors=[rgb],
                line_radii=ui(LINE_UI),
                draw_order=31.0,
            ),
        )
        if prev is not None and prev.shape == mv.shape and dt > 0:
            vel = (mv[:, :2] - prev[:, :2]) / dt
            self.rec.log(
                TRUE_MOVING_VELOCITY,
                self.rr.Arrows2D(origins=mv[:, :2], vectors=vel, colors=[rgb], radii=ui(THIN_UI), draw_order=31.0),
            )

    def _log_trace(self) -> None:
        (_, cv), (_, ct) = LAYER_STYLE["trace_vehicle"], LAYER_STYLE["trace_trailer"]
        self.rec.log(
            TRACE,
            self.rr.LineStrips2D(
                [self._trace_vehicle, self._trace_trailer],
                colors=[cv, ct],
                radii=self.rr.Radius.ui_points(THIN_UI),
                draw_order=10.0,
            ),
        )

    def close(self) -> None:
        """Flush the stream, close the file and move it onto ``path``. Idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._trace_vehicle:
            self._log_trace()
        # the axes fitted to the run's data replace the robot's limits the live view started with
        self.rec.send_blueprint(blueprint(self.bounds, float(self.params.hitch_limit_rad), self.fitted_limits()))
        self.rec.flush()
        self.rec.disconnect()
        if self.tmp_path is not None and self.path is not None:
            tmp, self.tmp_path = self.tmp_path, None
            replace_into_place(tmp, self.path)

    def abort(self) -> None:
        """Stop recording and remove the temporary file (nothing at ``path``)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.rec.disconnect()
        finally:
            if self.tmp_path is not None:
                self.tmp_path.unlink(missing_ok=True)
                self.tmp_path = None


def rrd_entity_paths(path: str | os.PathLike) -> dict[str, int]:
    """Entity path -> number of chunks in a ``.rrd`` (read back with ``rerun.chunk.RrdReader``)."""
    from rerun.chunk import RrdReader

    counts: dict[str, int] = {}
    for chunk in RrdReader(Path(path)).stream():
        counts[chunk.entity_path] = counts.get(chunk.entity_path, 0) + 1
    return counts
