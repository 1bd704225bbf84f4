"""Recorder helpers behind the :class:`nav.io.types.Recorder` protocol.

``NullRecorder`` drops everything (used when no recorder backend is available); ``FanoutRecorder``
forwards each message to several recorders (MCAP and Rerun at once). ``RecordingIO`` wraps any
:class:`RobotIO` so that every observation coming in and every command going out is recorded
exactly once, at the I/O boundary.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from nav.io.types import Command, GroundTruth, Observation, PlanInfo, Recorder, RobotIO


class NullRecorder:
    """A recorder that records nothing."""

    def observation(self, obs: Observation) -> None:
        pass

    def command(self, cmd: Command) -> None:
        pass

    def plan(self, info: PlanInfo) -> None:
        pass

    def close(self) -> None:
        pass


class FanoutRecorder:
    """Forward every message to each recorder in turn; ``close`` closes them all."""

    def __init__(self, recorders: Iterable[Recorder]) -> None:
        self.recorders: list[Recorder] = list(recorders)

    def observation(self, obs: Observation) -> None:
        for r in self.recorders:
            r.observation(obs)

    def command(self, cmd: Command) -> None:
        for r in self.recorders:
            r.command(cmd)

    def plan(self, info: PlanInfo) -> None:
        for r in self.recorders:
            r.plan(info)

    def ground_truth(self, gt: GroundTruth) -> None:
        """Optional hook (not in the protocol): forwarded to the recorders that have it."""
        for r in self.recorders:
            hook = getattr(r, "ground_truth", None)
            if hook is not None:
                hook(gt)

    def close(self) -> None:
        errors: list[BaseException] = []
        for r in self.recorders:
            try:
                r.close()
            except Exception as exc:  # close all of them, then report the first failure
                errors.append(exc)
        if errors:
            raise errors[0]

    def keep_partial(self, path: str | os.PathLike) -> Path | None:
        """A run cut short: the recorder that can (``keep_as``, the MCAP bag) finishes what it has
        under ``path``; the others are aborted. Returns the kept file, or None."""
        kept: Path | None = None
        errors: list[BaseException] = []
        for r in self.recorders:
            try:
                keep = getattr(r, "keep_as", None)
                if keep is not None and kept is None:
                    kept = Path(keep(path))
                else:
                    getattr(r, "abort", r.close)()
            except Exception as exc:  # keep/abort all of them, then report the first failure
                errors.append(exc)
        if errors:
            raise errors[0]
        return kept

    def abort(self) -> None:
        """Drop every recorder's unfinished output (``abort()``; ``close()`` for one without it)."""
        errors: list[BaseException] = []
        for r in self.recorders:
            try:
                getattr(r, "abort", r.close)()
            except Exception as exc:  # abort all of them, then report the first failure
                errors.append(exc)
        if errors:
            raise errors[0]


class RecordingIO:
    """A :class:`RobotIO` that records every message crossing it, then passes it on."""

    def __init__(self, io: RobotIO, recorder: Recorder) -> None:
        self.io = io
        self.recorder = recorder

    def reset(self) -> Observation:
        obs = self.io.reset()
        self.recorder.observation(obs)
        return obs

    def observe(self) -> Observation:
        return self.io.observe()  # the same observation was recorded when it arrived

    def send(self, cmd: Command) -> Observation:
        self.recorder.command(cmd)
        obs = self.io.send(cmd)
        self.recorder.observation(obs)
        return obs

    def now_s(self) -> float:
        return self.io.now_s()

    def ground_truth(self) -> GroundTruth | None:
        """The adapter's judge-only truth (None for a real robot), recorded when the recorder has
        the optional ``ground_truth`` hook (MCAP: /trailer_twin/state_true)."""
        read = getattr(self.io, "ground_truth", None)
        gt = read() if read is not None else None
        hook = getattr(self.recorder, "ground_truth", None)
        if gt is not None and hook is not None:
            hook(gt)
        return gt

    def close(self) -> None:
        self.io.close()
