"""Log-replay adapter: a recorded run played back through the :class:`RobotIO` protocol.

Sources: an HDF5 dataset (``.h5``, schema v1, read and validated by
:func:`datagen.io.read_dataset`), one trajectory of it; or a ROS 2 bag (``.mcap``: the ``run.mcap``
of ``nav run``, a twin rollout bag, or a real robot's ``ros2 bag record -s mcap``), turned into the
same trajectory by :func:`datagen.mcap_import.import_bag` (standard topics, resampled to 10 Hz).
Each ``send`` advances the log by one recorded step, whatever the command says
(the log is open loop), and the commands the stack sent are kept in ``sent`` beside the commands
the log recorded (``recorded_input``), so a controller can be compared against a logged run
offline. The schema holds no LiDAR, so replayed observations carry ``scan=None``. Each step is
checked as it is read (:func:`nav.io.validate.check_observation`, the wire's checks for a log): a
step with non-finite values is refused, never half-used (the last good observation is handed out
again at the step's time), counted and logged once (``wire`` in result.json). MCAP recordings
of ``nav run`` are rendered for viewing by ``python -m nav replay run.mcap`` (nav.recording).
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from datagen.io import Dataset, read_dataset
from datagen.mcap_import import BagOptions, import_bag, parse_topics
from nav.io.types import Command, Observation
from nav.io.validate import WireGate, check_observation
from twin.state import IOMEGA, IZETA, hitch_angle, wrap_angle


class ReplayFinished(EOFError):
    """Raised by ``send`` when the log has no further step."""


def _load(path: str | os.PathLike) -> Dataset:
    """Dataset from an .h5 file or a one-trajectory Dataset from an .mcap bag (one-line errors)."""
    if str(path).lower().endswith(".mcap"):
        opts = BagOptions()  # the standard topics and joint names; trailer, payload, ... from the bag
        traj = import_bag(os.fspath(path), opts, parse_topics(None))  # McapImportError, one line, on a bad bag
        return Dataset(dt_s=float(opts.dt), config={"source": str(path)}, trajectories=[traj])
    return read_dataset(path)  # DatasetError (one line) on a bad file


class ReplayIO:
    """:class:`nav.io.types.RobotIO` that replays one trajectory of an HDF5 dataset."""

    def __init__(self, path: str | os.PathLike, trajectory: str | int = 0) -> None:
        self.path = str(path)
        self.dataset = _load(path)
        if not self.dataset.trajectories:
            raise ValueError(f"{self.path}: dataset holds no trajectory")
        if isinstance(trajectory, int):
            if not 0 <= trajectory < len(self.dataset.trajectories):
                raise ValueError(
                    f"{self.path}: trajectory index {trajectory} out of range (0..{len(self.dataset.trajectories) - 1})"
                )
            self.traj = self.dataset.trajectories[trajectory]
        else:
            try:
                self.traj = self.dataset.get(trajectory)
            except KeyError:
                raise ValueError(
                    f"{self.path}: no trajectory '{trajectory}' (have {self.dataset.ids()[:5]}...)"
                ) from None
        self.dt_s = float(self.dataset.dt_s)
        self.k = 0
        self.sent: list[Command] = []
        self.gate = WireGate()
        self._good: Observation | None = None  # the last step that passed the checks

    def __len__(self) -> int:
        return len(self.traj.t)

    @property
    def finished(self) -> bool:
        return self.k >= len(self) - 1

    def _obs(self, k: int) -> Observation:
        obs = self._read(k)
        bad = check_observation(obs)
        if bad is None:
            self.gate.accept("pose", "log", obs.t_s)
            self._good = obs
            return obs
        self.gate.refuse("pose", "log", bad)
        if self._good is None:
            raise ValueError(f"{self.path}: step {k} of '{self.traj.id}' refused ({bad.reason}: {bad.detail})")
        t = float(self.traj.t[k])
        return dataclasses.replace(self._good, t_s=t if np.isfinite(t) else self._good.t_s)

    def _read(self, k: int) -> Observation:
        s = np.asarray(self.traj.state[k], dtype=float).copy()
        return Observation(
            t_s=float(self.traj.t[k]),
            state=s,
            input_meas=np.asarray(self.traj.input_meas[k], dtype=float).copy(),
            hitch_angle_rad=float(hitch_angle(s)),
            imu_yaw_rad=float(wrap_angle(s[IZETA])),
            imu_yaw_rate_rad_s=float(s[IOMEGA]),
            scan=None,
        )

    def reset(self) -> Observation:
        self.k = 0
        self.sent = []
        return self._obs(0)

    def observe(self) -> Observation:
        return self._obs(self.k)

    def recorded_input(self) -> np.ndarray:
        """The command the log applied over [t_k, t_k + dt) at the current step."""
        return np.asarray(self.traj.input[self.k], dtype=float).copy()

    def send(self, cmd: Command) -> Observation:
        if self.finished:
            raise ReplayFinished(f"{self.path}: end of trajectory '{self.traj.id}' ({len(self)} steps)")
        self.sent.append(cmd)
        self.k += 1
        return self._obs(self.k)

    def now_s(self) -> float:
        return float(self.traj.t[self.k])

    def result_extras(self) -> dict:
        """The ``wire`` section of result.json (steps refused by the checks)."""
        return {"wire": self.gate.summary()}

    def ground_truth(self):
        """A log holds no collision report: nothing to judge with."""
        return None

    def close(self) -> None:
        pass
