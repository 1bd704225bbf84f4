"""The search lattice of one vehicle-trailer system, derived from its geometry (``SystemParams``,
read from the MJCF) and ``PlannerConfig``: nothing here is tuned per asset.

- Curvature: ``tan(max_steer) / wheelbase``, times ``trailer_curvature_factor`` when towing.
- Hitch limit: ``hitch_limit_fraction`` of the MJCF's hitch joint range.
- Trailer pivot: the rigid axle (site ``axle``) or the footprint centre (``SystemParams.l_pivot_m``);
  the theta tables, the goal lead-in (``l_fh + l_pivot``) and the checks of every primitive, shot
  and lead-in sample (vehicle and trailer circles free, ``|theta| <= theta_max``) use it.
- Footprint: the covering circles of the MJCF's chassis and trailer footprint (twin.geometry).
- Passage width: the kinematic trailer (nav.planner.trailer) in a steady turn holds the hitch
  angle where ``dtheta/ds = 0``: ``kappa (l_pivot + l_fh cos theta) = sin theta``, so the tightest
  radius it can drive for long within ``theta_max`` is

      R_ss = (l_pivot + l_fh cos theta_max) / sin theta_max

  (1.56 m for the platform trolley, 2.26 m for the luggage cart, 3.05 m for a trolley whose axle is
  2.5 m behind the hitch). In that turn the pivot runs on ``sqrt(R_ss^2 + l_fh^2 - l_pivot^2)``
  inside the rear axle's circle: the train sweeps a band wider than the vehicle by that off-tracking,
  half of it on each side of the path (``turn_margin_m``: 0.28 m, 0.45 m, 0.64 m). The obstacle
  heuristic charges more for cells narrower than that (``PlannerConfig.narrow_passage_cost``), and
  the bench's map generator requires a passage that wide (benchmarks.planner_bench.passable).
- Closed-set key: the hitch-angle bins (``hitch_bins_for``) grow with the pivot distance.
- Reach: how far the train's covering circles extend from the rear axle at any hitch angle
  (``train_reach_m``); every map the planner cuts round a pose or a path to check the train on
  (``HybridAStar.crop_for``) reaches that far beyond it, as outside a cut counts as blocked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from nav.planner.config import PlannerConfig
from twin.geometry import CircleCover
from twin.params import SystemParams


@dataclass(frozen=True)
class Lattice:
    kappa_vehicle: float  # tan(max_steer) / wheelbase: the vehicle's own curvature limit (1/m)
    kappa_towing: float  # the lattice's largest curvature when towing (1/m)
    theta_max: float  # forward hitch limit of the plan (rad)
    steady_radius_m: float  # R_ss above: the tightest steady turn within theta_max
    shot_radius_m: float  # Dubins radius of the analytic expansion when towing
    turn_margin_m: float  # half the off-tracking of the steady turn at R_ss
    hitch_bins: int  # lattice bins of the hitch angle (closed-set key), over [-theta_max, theta_max]


def steady_turn_radius_m(params: SystemParams, theta_rad: float) -> float:
    """Rear-axle radius of the steady turn that holds the kinematic trailer at hitch angle ``theta``."""
    s = math.sin(theta_rad)
    if s <= 1e-9:
        return math.inf
    return (params.l_pivot_m + params.l_fh_m * math.cos(theta_rad)) / s


def hitch_bins_for(params: SystemParams, cfg: PlannerConfig) -> int:
    """Hitch-angle bins of the closed set's key: ``2 floor(l_pivot / (4 xy_resolution)) + 1``, odd so
    that a straight trailer sits mid-bin. The hitch angle decays ~e^-1 over ``l_pivot`` of driving:
    a trailer remembers a swing-out for that long, and for every 4 lattice cells (2 m) of that memory
    the key splits the hitch range once more on each side. 1 (the plain key) for the trolley and
    the cart, 3 for a 2.5-3.9 m pivot."""
    return 2 * int(math.floor(params.l_pivot_m / (4.0 * cfg.xy_resolution_m))) + 1


def train_reach_m(params: SystemParams, vehicle: CircleCover, trailer: CircleCover) -> float:
    """The farthest any covering circle's edge lies from the rear axle, at any hitch angle (m).

    Vehicle circles sit at ``x_f + o e_psi``; trailer circles at ``x_f - l_fh e_psi + (o - l_hr) e_zeta``,
    at most ``l_fh + |o - l_hr|`` from the rear axle (the hitch straight behind or swung out)."""
    v = float(max(abs(float(o)) for o in vehicle.offsets_m)) + float(vehicle.radius_m)
    t = params.l_fh_m + float(max(abs(float(o) - params.l_hr_m) for o in trailer.offsets_m)) + float(trailer.radius_m)
    return max(v, t)


def lattice_for(params: SystemParams, cfg: PlannerConfig) -> Lattice:
    kappa_v = math.tan(params.max_steer_rad) / params.wheelbase_m
    kappa_t = cfg.trailer_curvature_factor * kappa_v
    theta_max = cfg.hitch_limit_fraction * params.hitch_limit_rad
    r_ss = steady_turn_radius_m(params, theta_max)
    r_shot = cfg.shot_radius_factor / kappa_t
    inner = r_ss * r_ss + params.l_fh_m**2 - params.l_pivot_m**2
    turn = 0.5 * (r_ss - math.sqrt(max(inner, 0.0)))
    bins = cfg.hitch_bins if cfg.hitch_bins is not None else hitch_bins_for(params, cfg)
    return Lattice(
        kappa_vehicle=kappa_v,
        kappa_towing=kappa_t,
        theta_max=theta_max,
        steady_radius_m=r_ss,
        shot_radius_m=r_shot,
        turn_margin_m=turn,
        hitch_bins=int(bins),
    )
