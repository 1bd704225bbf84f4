"""``docs/parameters.md``: every component config's table, rendered from the config dataclasses.

``python -m trailer_twin.paramtable`` rewrites the file; ``--check`` exits 1 (one line) when it is
out of date. The renderer is :mod:`ttutil.paramtable`; this module only lists the configs (it sits
above every package, so it may import them all).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from datagen.config import DatagenConfig, RandomisationConfig
from experiments.config import EvalConfig, FigureEight, TurnCourse
from nav.config import LoopConfig
from nav.mpc.config import MPCConfig
from nav.perception.config import PerceptionConfig
from nav.planner.config import PlannerConfig
from training.residual import ResidualConfig
from training.train import TrainConfig
from ttutil.atomic import replace_into_place, temp_path_beside
from ttutil.paramtable import render_section
from twin.config import NoiseConfig, PushConfig, TwinConfig
from twin.paper import Horizon

DOC = Path(__file__).resolve().parents[1] / "docs" / "parameters.md"

HEADER = """# Parameters

Every component's configuration record: each field's type, default, unit and meaning, generated
from the config dataclasses by `python -m trailer_twin.paramtable` (a test fails when this file
and the configs disagree; edit the configs, then regenerate). A meaning is the field's declared
`ttutil.fields.param` help, else its comment in the source. A scenario overrides the nav sections
with `[nav.<section>]` tables ([navigation.md](navigation.md)); the horizon keys a section takes
are `nav.config.HORIZON_KEYS` (`[nav.mpc]` `N`, `n_c`; `[nav.residual]` `horizon`, `n_c`; `n_f` and
`dt_s` are the model's).
"""


def sections() -> list[tuple[str, type, str]]:
    """``(title, config class, one-line intro)`` in the order of the file."""
    return [
        ("Shared horizon", Horizon, "the record the MPC, residual, training and evaluation configs hold"),
        ("Twin", TwinConfig, "one simulated robot"),
        ("Twin sensor noise", NoiseConfig, "`TwinConfig.noise`"),
        ("Twin pushes", PushConfig, "`TwinConfig.pushes`"),
        ("Datagen", DatagenConfig, "`make datagen`"),
        ("Datagen randomisation", RandomisationConfig, "`DatagenConfig.randomisation`"),
        ("Training", TrainConfig, "the nominal model (`python -m training`)"),
        ("Residual", ResidualConfig, "the online residual (`[nav.residual]`)"),
        ("MPC", MPCConfig, "`[nav.mpc]`"),
        ("Planner", PlannerConfig, "hybrid A* (`[nav.planner]`)"),
        ("Perception", PerceptionConfig, "`[nav.perception]`"),
        ("Nav loop", LoopConfig, "`[nav.loop]`"),
        ("Evaluation", EvalConfig, "`make evaluate`"),
        ("Evaluation turn course", TurnCourse, "`EvalConfig.course`"),
        ("Evaluation figure eight", FigureEight, "`EvalConfig.eight`"),
    ]


def render() -> str:
    return HEADER + "".join("\n" + render_section(t, c, i) for t, c, i in sections())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m trailer_twin.paramtable", description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="exit 1 if docs/parameters.md is out of date")
    a = p.parse_args(argv)
    text = render()
    if a.check:
        if not DOC.is_file() or DOC.read_text() != text:
            print(f"{DOC}: out of date (run python -m trailer_twin.paramtable)", file=sys.stderr)
            return 1
        return 0
    tmp = temp_path_beside(DOC)
    tmp.write_text(text)
    replace_into_place(tmp, DOC)
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
