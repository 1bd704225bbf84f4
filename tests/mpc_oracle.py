"""The numpy glue as the compiled glue's oracle (nav.mpc.native): every solve of the MPC tests that
runs the compiled glue is repeated with the numpy path from the same warm start, and the two
solutions must agree within ``U_TOL`` / ``X_TOL`` / ``COST_RTOL``.

Why these tolerances: both paths give DAQP the same strictly convex QP, assembled in another
summation order (round-off ~1e-15 relative in H, g and the rows) and with the obstacle rows of a
stage in another order; DAQP's primal and dual tolerances are 1e-6, so a changed active-set path may
move the step by up to about that, and over the cold start's five SQP steps (and the converged
tests' fifteen) such differences contract. 1e-6 on the inputs (m/s, rad) and the predicted states
(m, rad) and 1e-6 relative on the cost are those solver tolerances; measured: see docs/navigation.md.
"""

from __future__ import annotations

import numpy as np

from nav.mpc.solver import MPC

U_TOL = 1e-6
X_TOL = 1e-6
COST_RTOL = 1e-6
STATS = {"checked": 0, "max_du": 0.0, "max_dx": 0.0}


def compare(sol, ref) -> None:
    """Assert the compiled glue's solution ``sol`` equals the numpy path's ``ref`` within tolerance."""
    assert sol.ok == ref.ok and sol.fallback == ref.fallback and sol.soft == ref.soft, (sol.status, ref.status)
    du = float(np.max(np.abs(sol.u_pred - ref.u_pred)))
    dx = float(np.max(np.abs(sol.x_pred - ref.x_pred)))
    assert du <= U_TOL, f"u_pred differs by {du:.3g} (compiled glue vs numpy)"
    assert dx <= X_TOL, f"x_pred differs by {dx:.3g} (compiled glue vs numpy)"
    assert abs(sol.cost - ref.cost) <= COST_RTOL * max(1.0, abs(ref.cost)), (sol.cost, ref.cost)
    STATS["checked"] += 1
    STATS["max_du"] = max(STATS["max_du"], du)
    STATS["max_dx"] = max(STATS["max_dx"], dx)


def checked_solve(monkeypatch) -> None:
    """Patch MPC.solve: a compiled-glue solve is also solved by the numpy path and compared."""
    orig = MPC.solve

    def solve(self: MPC, *args, **kwargs):
        if self.glue != "c":
            return orig(self, *args, **kwargs)
        before = (None if self._U_warm is None else self._U_warm.copy(), self._direction)
        sol = orig(self, *args, **kwargs)
        after = (self._U_warm, self._direction)
        self._U_warm, self._direction = before
        self.glue = "python"
        try:
            ref = orig(self, *args, **kwargs)
        finally:
            self.glue = "c"
            self._U_warm, self._direction = after
        compare(sol, ref)
        return sol

    monkeypatch.setattr(MPC, "solve", solve)
