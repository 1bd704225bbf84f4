"""The paper's fixed numbers (Sec. VI-A/B), each typed once: every config default reads it from here.

The twin is the lowest layer that uses one of them (the 10 Hz control period), so they live here,
beside ``twin.params``; datagen, training, nav and experiments derive their defaults from these
names and never re-type a value. Everything the paper leaves open is chosen (with its reason) in
the config that owns it (``nav.mpc.config``, ``training.residual``, ...), not here.

:class:`Horizon` is the one record of the parameters the MPC, the online residual, training and
evaluation share (N, n_c, n_f, dt); each of their configs holds a ``horizon: Horizon`` field,
never its own copies. In a ``nav run`` ``nav.config.resolve_config`` builds one record (N and n_c
from the scenario, n_f and dt_s from the model checkpoint) and hands it to the MPC and the residual.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Final

from ttutil.fields import param


@dataclass(frozen=True)
class Horizon:
    """The prediction horizon the MPC, the residual, training and evaluation share."""

    N: int = param(30, "prediction steps of the MPC = rolling-training horizon (Sec. VI-A)", lo=1, hi=1000)
    n_c: int = param(15, "cut-off step of lambda_e(k) (eq. 8)", lo=1, hi=1000)
    n_f: int = param(3, "history frames of the MLP feature (n_f + 1 frames)", lo=0, hi=50)
    dt_s: float = param(0.1, "step: command / LiDAR / MPC period (10 Hz)", unit="s", lo=1e-6)

    def __post_init__(self) -> None:
        bad = [
            f"{k} = {getattr(self, k)!r}"
            for k, ok in (
                ("N", self.N >= 1),
                ("n_c", self.n_c >= 1),
                ("n_f", self.n_f >= 0),
                ("dt_s", self.dt_s > 0.0),
            )
            if not ok
        ]
        if bad:
            raise ValueError(f"Horizon: invalid {', '.join(bad)} (N >= 1, n_c >= 1, n_f >= 0, dt_s > 0)")

    def replace(self, **changes: Any) -> Horizon:
        """This record with ``changes`` (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class HorizonView:
    """Read-through of the :class:`Horizon` a config holds: ``N``, ``n_c``, ``n_f``, ``dt_s`` (the record is the one
    copy; the MPC, residual, training and evaluation configs and the navigation stack derive from this)."""

    horizon: Horizon

    @property
    def N(self) -> int:
        """The horizon's N (prediction / rolling steps)."""
        return self.horizon.N

    @property
    def n_c(self) -> int:
        """The horizon's n_c (cut-off step of lambda_e)."""
        return self.horizon.n_c

    @property
    def n_f(self) -> int:
        """The horizon's n_f (history frames)."""
        return self.horizon.n_f

    @property
    def dt_s(self) -> float:
        """The horizon's step."""
        return self.horizon.dt_s


PAPER_HORIZON: Final[Horizon] = Horizon()  # N = 30, n_c = 15, n_f = 3, dt = 0.1 s (Sec. VI-A/B)

CONTROL_DT_S: Final[float] = PAPER_HORIZON.dt_s  # the robot's control period (10 Hz): the horizon's step
N_T: Final[int] = 200  # n_t: online residual training window (ticks)
N_E: Final[int] = 15  # n_e: evaluation window of sigma_f, sigma_fe, sigma_w (ticks)
EPSILON: Final[float] = 0.5  # epsilon: s_e = 1 iff sigma_fe / sigma_f < epsilon (eq. 8)

__all__ = ["CONTROL_DT_S", "EPSILON", "N_E", "N_T", "PAPER_HORIZON", "Horizon", "HorizonView"]
