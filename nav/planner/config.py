"""Hybrid A* settings. The paper uses hybrid A* (Dolgov et al. 2010) for the Ackermann vehicle but gives
no numbers; each default below says why it was chosen."""

from __future__ import annotations

from dataclasses import dataclass, fields

from twin.geometry import DEFAULT_TRAILER_CIRCLES, DEFAULT_VEHICLE_CIRCLES


@dataclass(frozen=True)
class PlannerConfig:
    # --- search lattice (Dolgov: coarse cells, continuous poses inside them) ---
    xy_resolution_m: float = 0.5  # ~ the vehicle's half-length; the collision grid stays at 0.1 m
    yaw_bins: int = 72  # 5 deg: a 0.8 m arc at the minimum radius turns ~40 deg = 8 bins
    n_steer: int = 5  # curvatures -k..k incl. straight; 5 is Dolgov's usual set
    step_m: float = 0.8  # arc per expansion: longer than the cell diagonal (0.71 m) so children leave it
    path_spacing_m: float = 0.1  # output pose spacing; MPC reference at v_max * dt = 0.15 m or finer
    # --- kinematic limits ---
    trailer_curvature_factor: float = 0.8  # tow with 80% of the vehicle's max curvature: MPC keeps
    #                                        steering authority and the hitch stays off its limit
    hitch_limit_fraction: float = 0.8  # planned |theta| <= 0.8 hitch_limit_rad (kinematic trailer)
    # Hitch-angle bins of the closed set's key (over [-theta_max, theta_max]); None: from the trailer
    # (nav.planner.lattice: 1 up to a 2 m pivot, the trolley and the cart; 3 for a 2.5 m axle). With
    # more than one, a cell reached first with the trailer swung out does not close it for a pose with
    # the trailer straight behind, which a long trailer needs (its hitch angle is remembered for ~l_p).
    hitch_bins: int | None = None
    # Obstacle heuristic: a step through a lattice cell too narrow to turn the train in (clearance
    # below the widest circle + safety_margin_m + nav.planner.lattice turn_margin_m, half the
    # off-tracking of the tightest steady turn) costs 1 + this per metre instead of 1, so the search
    # heads for passages it can turn through and floods a narrow gap only when there is no other
    # way (it stays admissible for reachability: nothing is blocked). 0: plain distance. 4: the
    # 384^2 / 17 % bench maps solve 19 of 20 with a median of ~165 expansions (0: 17, ~350)
    narrow_passage_cost: float = 4.0
    shot_radius_factor: float = 1.25  # analytic expansion on a slightly wider radius than the lattice:
    #                                   long max-curvature arcs would drive the hitch to its limit
    # --- footprint ---
    n_vehicle_circles: int = DEFAULT_VEHICLE_CIRCLES
    n_trailer_circles: int = DEFAULT_TRAILER_CIRCLES
    safety_margin_m: float = 0.05  # on top of the circles (which already over-cover the rectangles)
    start_relax_depth: int = 3  # the first 3 primitives (2.4 m) from a start inside the margin need
    #                             only not get closer than the start; then the full margin applies
    #                             (0: no relaxation)
    replan_margin_m: float = 0.0  # replan only on a real overlap, so sensor noise doesn't thrash it
    # --- costs / heuristic ---
    heuristic_weight: float = 1.5  # weighted A*: ~5x fewer expansions, paths within ~1.5x optimal cost
    steer_cost: float = 0.05  # per m, times |kappa|/kappa_max: prefer straight driving
    steer_change_cost: float = 0.2  # per switch, times |dkappa|/kappa_max: smooth references for MPC
    clearance_cost: float = 0.5  # per m driven, times (1 - clearance/preferred_clearance_m) when
    preferred_clearance_m: float = 0.5  # closer than this: keeps the reference off obstacles
    #                                     (Dolgov's Voronoi-field idea, simplified), room for d_safe
    dubins_heuristic_within_m: float = 6.0  # Dubins length dominates the 2D heuristic only near the goal
    # --- reversing (rigid-axle trailers only: PlannerConfig.reverse) ---
    # "auto": reverse primitives when the trailer's MJCF has a rigid axle (SystemParams.l_axle_m, the
    # ``axle`` site), whose no-slip point makes the reversing kinematics exact; castor trailers (no
    # axle: their yaw is set by castor friction, not a kinematic constraint) stay forward-only.
    # "off": forward-only for every trailer.
    reverse: str = "auto"
    reverse_cost_factor: float = 3.0  # a metre reversed costs 3 driven forward: reversing a trailer
    #                                    is unstable (the hitch angle grows), slow and hard to track,
    #                                    so it is chosen only where forward driving is much longer
    direction_change_cost_m: float = 4.0  # per cusp (stop, change gear, start), in metres of driving
    reverse_speed_m_s: float = 0.3  # the speed a reverse segment is planned (and timed) at
    # |theta| <= 0.5 hitch_limit_rad on reverse primitives (0.65 rad for the trolley, against 0.8 = 1.04
    # forward): backing up, the hitch angle is unstable, and the closed loop must have room to steer it
    # back from a tracking error before the planner's own limit (the loop's abort bound, nav.loop.planning).
    # At 0.8 the bay's plan (scenarios/plan_reverse_bay.toml) reversed at up to 1.01 rad.
    reverse_hitch_limit_fraction: float = 0.5
    # Clearance of reverse primitives (instead of safety_margin_m): the MPC keeps its covering circles
    # d_safe (0.1 m) off perception's obstacle circles, which reach up to 0.35 m in front of a wall
    # (nav.perception PerceptionConfig.wall_circle_setback), so a reverse path closer to a wall than
    # ~0.45 m is one the MPC cannot follow; forward it can slow, swerve and replan, backing up (the
    # trailer leads, its hitch unstable) it stood still at the bay mouth of
    # scenarios/nav_reverse_bay.toml, the plan swinging the trailer round the wall end.
    reverse_margin_m: float = 0.45
    # --- moving obstacles (tracked walkers), checked against the time each node is reached ---
    # A node's arrival time follows from its path length and the planned speed (cruise speed,
    # reached from the current speed at the robot's acceleration limit; reverse segments at
    # reverse_speed_m_s, plus a stop per cusp); there the walker's constant-velocity prediction
    # must keep the covering circles' radius + safety_margin_m + its uncertainty radius, which grows
    # with time: mover_radius0_m + mover_radius_rate_m_s * t. Static obstacles are unchanged.
    mover_horizon_s: float = 6.0  # predictions beyond this are not checked: the loop replans sooner,
    #                               and a 0.9 m/s walker's position is uncertain by metres by then
    mover_radius0_m: float = 0.1  # the tracker's position uncertainty (scan clustering, ~1 cell)
    mover_radius_rate_m_s: float = 0.15  # walkers change speed and heading: ~15 % of 1 m/s
    mover_max_detour_m: float = 2.0  # a walker-aware path at most this much longer than the static
    #                                  one (passing behind a walker is a swerve of a metre or two;
    #                                  more would be a loop to kill time, where waiting is better)
    # --- analytic expansion (Dubins shot) ---
    shot_always_within_m: float = 8.0  # try the shot from every node this close to the goal
    shot_every: int = 8  # ... and from every 8th node further away when the straight line looks open
    goal_lead_in_m: float | None = None  # straight approach before the goal; None -> l_fh + l_pivot (the
    #                                      rigid axle, else l_hr), so the trailer has one pivot length
    #                                      to align (theta decays ~e^-1 over l_pivot)
    goal_tolerance_m: float = 0.3  # a lattice node this close to the pre-goal also ends the search
    goal_yaw_tolerance_rad: float = 0.15
    # --- budgets (an unreachable goal returns None, never hangs) ---
    crop_margin_m: float = 10.0  # search inside bbox(start, goal) + margin; outside counts as blocked
    # The budget that decides a search's outcome: node expansions, so the same map gives the same
    # answer on an idle or a loaded machine.
    max_expansions: int = 30000
    # Wall-clock safety net, for a planner thread on a real robot only (nav.loop.async_plan): the
    # lock-step twin never passes it. Direct callers of HybridAStar.plan get it by default.
    time_budget_s: float = 1.5
    # --- asynchronous planning beside the 10 Hz loop (nav.loop.async_plan) ---
    # "auto": a worker thread on a robot with a wall clock, lock-step delivery in the twin;
    # "lockstep" / "thread" force one.
    async_mode: str = "auto"
    # Lock-step delivery: a search of n expansions is delivered max(1, ceil(n / this)) ticks after
    # it was requested. Measured throughput of this planner on one core of the development machine:
    # ~25 expansions per ms (ci_short, ci_corridor); 1000 per 0.1 s tick assumes less than half of
    # that, so the twin's delay is on the slow side of what the robot's computer achieves.
    expansions_per_tick: int = 1000

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "async_mode":
                if v not in ("auto", "lockstep", "thread"):
                    raise ValueError(f"PlannerConfig.async_mode must be auto, lockstep or thread, got {v!r}")
            elif f.name == "reverse":
                if v not in ("auto", "off"):
                    raise ValueError(f"PlannerConfig.reverse must be auto or off, got {v!r}")
            elif f.name == "reverse_cost_factor":
                if v < 1.0:
                    raise ValueError(f"PlannerConfig.reverse_cost_factor must be >= 1, got {v}")
            elif f.name == "goal_lead_in_m":
                if v is not None and v < 0:
                    raise ValueError(f"PlannerConfig.goal_lead_in_m must be >= 0 or None, got {v}")
            elif f.name == "hitch_bins":
                if v is not None and (int(v) != v or v < 1):
                    raise ValueError(f"PlannerConfig.hitch_bins must be an integer >= 1 or None, got {v}")
            elif f.name in (
                "yaw_bins",
                "n_steer",
                "n_vehicle_circles",
                "n_trailer_circles",
                "shot_every",
                "max_expansions",
                "expansions_per_tick",
            ):
                if int(v) != v or v < 1:
                    raise ValueError(f"PlannerConfig.{f.name} must be an integer >= 1, got {v}")
            elif f.name == "start_relax_depth":
                if int(v) != v or v < 0:
                    raise ValueError(f"PlannerConfig.start_relax_depth must be an integer >= 0, got {v}")
            elif f.name in (
                "safety_margin_m",
                "reverse_margin_m",
                "replan_margin_m",
                "steer_cost",
                "steer_change_cost",
                "dubins_heuristic_within_m",
                "shot_always_within_m",
                "crop_margin_m",
                "clearance_cost",
                "direction_change_cost_m",
                "mover_radius0_m",
                "mover_radius_rate_m_s",
                "mover_max_detour_m",
                "narrow_passage_cost",
            ):
                if v < 0:
                    raise ValueError(f"PlannerConfig.{f.name} must be >= 0, got {v}")
            elif v <= 0:
                raise ValueError(f"PlannerConfig.{f.name} must be > 0, got {v}")
        if self.n_steer % 2 == 0:
            raise ValueError(f"PlannerConfig.n_steer must be odd (straight included), got {self.n_steer}")
        if self.trailer_curvature_factor > 1.0 or self.hitch_limit_fraction > 1.0:
            raise ValueError("PlannerConfig.trailer_curvature_factor and hitch_limit_fraction must be <= 1")
        if self.reverse_hitch_limit_fraction > self.hitch_limit_fraction:
            raise ValueError(
                "PlannerConfig.reverse_hitch_limit_fraction must be <= hitch_limit_fraction, "
                f"got {self.reverse_hitch_limit_fraction} > {self.hitch_limit_fraction}"
            )
        if self.heuristic_weight < 1.0:
            raise ValueError(f"PlannerConfig.heuristic_weight must be >= 1, got {self.heuristic_weight}")
