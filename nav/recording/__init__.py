"""Run recordings: ROS 2 MCAP bags and Rerun views of what crosses the I/O layer.

```python
from nav.recording import McapRecorder, RerunRecorder, MultiRecorder, NullRecorder, open_recorders
rec = open_recorders(out_dir, params, rerun=True)   # run.mcap (+ run.rrd); a MultiRecorder
```
``python -m nav replay run.mcap [--out run.rrd]`` renders a recorded bag into Rerun
(:func:`nav.recording.replay.main`). Topics and entity paths: README.md ("Recordings").
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from nav.io.recorders import FanoutRecorder, NullRecorder
from nav.recording.mcap_recorder import McapRecorder

# Fan out to several recorders (MCAP and Rerun at once); forwards the optional ground_truth hook.
RecorderHub = FanoutRecorder
MultiRecorder = FanoutRecorder

MCAP_NAME = "run.mcap"
RRD_NAME = "run.rrd"


def __getattr__(name: str):
    # Lazy: importing rerun costs ~0.5 s and is only needed with --rerun / replay.
    if name == "RerunRecorder":
        import importlib

        return importlib.import_module("nav.recording.rerun_recorder").RerunRecorder
    raise AttributeError(f"module 'nav.recording' has no attribute {name!r}")


def open_recorders(
    out_dir: str | os.PathLike,
    params,
    *,
    mcap: bool = True,
    rerun: bool = False,
    spawn: bool = False,
    run_info: Mapping[str, Any] | None = None,
    t0_ns: int | None = None,
) -> FanoutRecorder:
    """The recorders of one ``nav run``: ``DIR/run.mcap`` and, with ``rerun``, ``DIR/run.rrd``
    (``spawn`` streams to a viewer instead of saving). The bag's clock is Unix time: t_s = 0 of the
    run lands on ``t0_ns`` (default: now, the run's start), kept in the bag's metadata as ``t0_ns``."""
    out = Path(out_dir)
    recs: list = []
    if mcap:
        t0 = time.time_ns() if t0_ns is None else int(t0_ns)
        recs.append(McapRecorder(out / MCAP_NAME, params, run_info=run_info, t0_ns=t0))
    if rerun or spawn:
        from nav.recording.rerun_recorder import RerunRecorder  # lazy: Rerun (~0.5 s), only with --rerun

        recs.append(
            RerunRecorder(
                None if spawn else out / RRD_NAME,
                params,
                spawn=spawn,
                run_info=dict(run_info) if run_info is not None else None,
            )
        )
    return FanoutRecorder(recs)


__all__ = [
    "MCAP_NAME",
    "McapRecorder",
    "MultiRecorder",
    "NullRecorder",
    "RRD_NAME",
    "RecorderHub",
    "RerunRecorder",
    "open_recorders",
]
