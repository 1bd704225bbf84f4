"""Seeded fuzz of everything a user can hand the project: scenarios (as data and as bytes), [nav.*]
overrides, CLI arguments, dataset files, checkpoints and import-mcap flags.

Each generated input must either be accepted or refused with the module's own one-line error
(a ValueError subclass naming the problem): never another exception (a traceback for the user),
never a hang, never a half-written file. The generators are seeded, so a failure names a case
that reproduces. Library-level validators run in-process (a few hundred cases in seconds); a
handful of CLI subprocesses check the same at the command line.

A hang guard (SIGALRM) turns a validator that never returns into a failure of that case.
"""

from __future__ import annotations

import copy
import json
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import tomllib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SEED = 20261216
HANG_S = 60  # per case; the validators take milliseconds


class Hang(Exception):
    pass


@contextmanager
def hang_guard(what: str) -> Iterator[None]:
    def on_alarm(signum, frame):
        raise Hang(f"{what}: still running after {HANG_S} s")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(HANG_S)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _one_line_error(exc: BaseException, allowed: tuple[type[BaseException], ...], case: str) -> None:
    if not isinstance(exc, allowed):
        raise AssertionError(f"{case}: {type(exc).__name__} escaped (a traceback for the user): {exc}") from exc
    text = str(exc)
    assert text and "\n" not in text.strip(), f"{case}: not one line: {text!r}"


def expect_clean(fn: Callable[[], Any], allowed: tuple[type[BaseException], ...], case: str) -> Any:
    """``fn()`` returns, or raises one of ``allowed`` with a one-line message."""
    with hang_guard(case):
        try:
            return fn()
        except Hang:
            raise
        except Exception as exc:  # noqa: BLE001 - the point: which exception escaped
            _one_line_error(exc, allowed, case)
    return None


# a pool of values that do not belong anywhere
WEIRD: list[Any] = [
    None,
    True,
    False,
    -1,
    0,
    -0.0,
    1e300,
    -1e300,
    1e-300,
    10**30,
    -(10**30),
    "x",
    "",
    "nan",
    "1e9",
    [],
    [1, 2, 3],
    [[1, 2]],
    {},
    {"a": 1},
    -5.5,
    2.5,
    1e9,
    3,
    "platform_trolley",
    [None],
]
NUMS: list[float] = [math.nan, math.inf, -math.inf]  # only valid in Python dicts (TOML has nan/inf too)


def weird(rng: random.Random) -> Any:
    return copy.deepcopy(rng.choice(WEIRD + NUMS))


BASE_SCENARIO = tomllib.loads((ROOT / "scenarios" / "ci_short.toml").read_text())

SCENARIO_PATHS: list[tuple] = [
    ("name",),
    ("trailer",),
    ("payload_kg",),
    ("friction",),
    ("terrain",),
    ("time_limit_s",),
    ("seed",),
    ("start",),
    ("start", "x"),
    ("start", "yaw"),
    ("goal",),
    ("goal", "x"),
    ("goal", "tolerance_m"),
    ("obstacles",),
    ("obstacles", 0),
    ("obstacles", 0, "r"),
    ("obstacles", 0, "type"),
    ("obstacles", 1, "length"),
    ("obstacles", 1, "yaw"),
    ("dynamic",),
    ("dynamic", 0, "r"),
    ("dynamic", 0, "speed"),
    ("dynamic", 0, "waypoints"),
    ("dynamic", 0, "loop"),
    ("noise",),
    ("push",),
    ("friction_patches",),
    ("nav",),
    ("nav", "loop"),
    ("description",),
    ("unknown_key",),
]

NAV_FIELDS: dict[str, list[str]] = {
    "loop": ["cruise_speed_m_s", "stall_s", "max_plan_failures", "goal_slowdown_m", "creep_speed_m_s", "nope"],
    "mpc": ["d_safe_m", "lambda_f", "v_max_m_s", "soft_strategy", "sqp_iters", "steer_max_rad", "n_f", "N"],
    "planner": ["xy_resolution_m", "yaw_bins", "max_expansions", "time_budget_s", "goal_lead_in_m"],
    "perception": ["resolution_m", "map_size_xy_m", "l_miss", "dbscan_min_samples", "max_obstacles"],
    "residual": ["n_t", "epsilon", "hidden", "lr", "weighting", "seed"],
    "bogus": ["x"],
}


def _set(d: Any, path: tuple, value: Any) -> None:
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value


def mutate_scenario(rng: random.Random) -> dict:
    data = copy.deepcopy(BASE_SCENARIO)
    for _ in range(rng.randint(1, 3)):
        kind = rng.random()
        if kind < 0.55:
            path = rng.choice(SCENARIO_PATHS)
            try:
                if rng.random() < 0.15 and len(path) == 1:
                    data.pop(path[0], None)
                else:
                    _set(data, path, weird(rng))
            except (KeyError, IndexError, TypeError):
                pass
        elif kind < 0.9:
            sec = rng.choice(list(NAV_FIELDS))
            data.setdefault("nav", {})
            if not isinstance(data["nav"], dict):
                data["nav"] = {}
            data["nav"].setdefault(sec, {})[rng.choice(NAV_FIELDS[sec])] = weird(rng)
        else:  # a walker somewhere, maybe on the robot
            data.setdefault("dynamic", [])
            if isinstance(data["dynamic"], list):
                data["dynamic"].append(
                    {
                        "r": rng.choice([0.3, 0.5]),
                        "speed": 0.5,
                        "waypoints": [[rng.uniform(-1, 2), rng.uniform(-1, 1)], [5.0, 5.0]],
                    }
                )
    return data


def test_fuzz_scenarios_as_data() -> None:
    from nav.scenario import ScenarioError, check_scenario_geometry, parse_scenario
    from twin.trailers import rated_payload_kg

    rng = random.Random(SEED)
    accepted = refused = 0
    for i in range(300):
        data = mutate_scenario(rng)
        case = f"scenario case {i} (seed {SEED}): {json.dumps(data, default=str)[:300]}"

        def load(data=data, i=i):
            sc = parse_scenario(data, f"fuzz{i}.toml")
            sc.twin_config()
            check_scenario_geometry(sc)
            return sc

        sc = expect_clean(load, (ScenarioError,), case)
        if sc is None:
            refused += 1
        else:
            accepted += 1
            assert math.isfinite(sc.payload_kg) and 0 <= sc.payload_kg <= rated_payload_kg(sc.trailer)
            assert 0 < sc.friction <= 2
    assert refused > 200 and accepted > 0  # the generator does produce both kinds


def test_fuzz_scenario_files_as_bytes(tmp_path: Path) -> None:
    from nav.scenario import ScenarioError, load_scenario

    base = (ROOT / "scenarios" / "ci_short.toml").read_bytes()
    rng = random.Random(SEED + 1)
    for i in range(150):
        b = bytearray(base)
        op = rng.random()
        if op < 0.3:  # flip bytes
            for _ in range(rng.randint(1, 8)):
                b[rng.randrange(len(b))] = rng.randrange(256)
        elif op < 0.5:  # truncate
            b = b[: rng.randrange(len(b))]
        elif op < 0.7:  # splice in junk
            pos = rng.randrange(len(b))
            b[pos:pos] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 40)))
        elif op < 0.8:  # deep nesting
            b = bytearray(b"x = " + b"[" * rng.randint(100, 5000))
        elif op < 0.9:  # other encodings
            b = bytearray(base.decode().encode(rng.choice(["utf-16", "utf-32", "latin-1"])) + "é".encode("latin-1"))
        else:  # a binary file
            b = bytearray(rng.randbytes(rng.randint(1, 4096)))
        p = tmp_path / f"case{i}.toml"
        p.write_bytes(bytes(b))
        expect_clean(lambda p=p: load_scenario(p), (ScenarioError,), f"bytes case {i} (seed {SEED + 1})")


def test_fuzz_config_overrides() -> None:
    from nav.config import LoopConfig
    from nav.mpc import MPCConfig
    from nav.perception import PerceptionConfig
    from nav.planner import PlannerConfig
    from training.residual import ResidualConfig
    from ttutil.overrides import OverrideError, apply_overrides

    rng = random.Random(SEED + 2)
    defaults = [LoopConfig(), MPCConfig(), PlannerConfig(), PerceptionConfig(), ResidualConfig()]
    for i in range(200):
        d = rng.choice(defaults)
        import dataclasses

        names = [f.name for f in dataclasses.fields(d)]
        ov = {rng.choice(names): weird(rng) for _ in range(rng.randint(1, 3))}
        res = expect_clean(
            lambda d=d, ov=ov: apply_overrides(d, ov, "nav.x", "fuzz"),
            (OverrideError,),
            f"override case {i}: {type(d).__name__} {ov}",
        )
        if res is not None:  # accepted: every value has the field's type and is finite
            for k, _v in ov.items():
                got = getattr(res, k)
                if isinstance(got, float):
                    assert math.isfinite(got)


def test_fuzz_datagen_arguments() -> None:
    from datagen import cli
    from datagen.config import DatagenConfigError
    from datagen.rollout import check_twin_configs

    rng = random.Random(SEED + 3)
    flags = {
        "--trajectories": ["0", "-3", "1e3", "x", "200000", "2"],
        "--steps": ["0", "100000000000", "5", "-1"],
        "--trailers": ["", "nope", "platform_trolley,,", "suitcase"],
        "--payloads": ["1e9", "-1", "nan", "inf", "x,1", "", "201", "5"],
        "--seed": ["-1", "x", "3"],
        "--friction": ["-1,1", "0,1", "1", "0.5,3", "nan,1", "a,b"],
        "--terrains": ["", "lava", "flat"],
        "--push-probability": ["2", "-0.1", "nan"],
    }
    for _i in range(150):
        argv = ["--out", "/nonexistent/x.h5"]
        for f in rng.sample(list(flags), rng.randint(1, 4)):
            argv += [f, rng.choice(flags[f])]

        def parse(argv=argv):
            try:
                args = cli.build_parser().parse_args(argv)
            except cli._UsageError as exc:
                raise ValueError(str(exc)) from None
            cfg = cli._build_config(args, cli._given_flags(argv))
            check_twin_configs(cfg)
            return cfg

        expect_clean(parse, (ValueError, DatagenConfigError), f"datagen argv {argv}")


@pytest.fixture(scope="module")
def dataset_file(tmp_path_factory) -> Path:
    from synthetic_plant import synthetic_dataset

    from datagen.io import write_dataset

    p = tmp_path_factory.mktemp("ds") / "d.h5"
    write_dataset(p, synthetic_dataset(n_traj=2, steps=40, seed=0))
    return p


def test_fuzz_dataset_files(tmp_path: Path, dataset_file: Path) -> None:
    import h5py

    from datagen.io import DatasetError, read_dataset

    rng = random.Random(SEED + 4)
    attrs = ["payload_kg", "friction", "wheelbase_m", "l_fh_m", "l_hr_m", "seed", "trailer", "terrain"]
    fields = ["t", "state", "state_true", "input", "input_meas"]
    root = ["schema_version", "dt_s", "config", "n_trajectories"]
    for i in range(80):
        p = tmp_path / f"d{i}.h5"
        shutil.copy(dataset_file, p)
        with h5py.File(p, "r+") as f:
            g = f["trajectories"][rng.choice(list(f["trajectories"]))]
            op = rng.random()
            if op < 0.35:
                v = weird(rng)
                key = rng.choice(attrs)
                if v is None or isinstance(v, (dict, list)):
                    g.attrs.pop(key, None) if key in g.attrs else None
                else:
                    g.attrs[key] = v
            elif op < 0.7:
                name = rng.choice(fields)
                a = np.array(g[name])
                a.flat[rng.randrange(a.size)] = rng.choice([1e300, -1e300, np.nan, np.inf, 2e6, 1e5])
                del g[name]
                g.create_dataset(name, data=a)
            elif op < 0.85:
                name = rng.choice(fields)
                del g[name]
                if rng.random() < 0.5:
                    g.create_dataset(name, data=np.zeros((3, 7)))
            else:
                v = weird(rng)
                key = rng.choice(root)
                if v is None or isinstance(v, (dict, list)):
                    del f.attrs[key]
                else:
                    f.attrs[key] = v
        expect_clean(lambda p=p: read_dataset(p), (DatasetError,), f"dataset case {i} (seed {SEED + 4})")
    if rng.random() < 2:  # truncated and junk files too
        junk = tmp_path / "junk.h5"
        junk.write_bytes(dataset_file.read_bytes()[:500])
        expect_clean(lambda: read_dataset(junk), (DatasetError,), "truncated dataset")


def test_fuzz_checkpoints(tmp_path: Path) -> None:
    from training.checkpoint import CheckpointError, load_nominal
    from training.compat import check_checkpoint_robot
    from twin.params import system_params

    params = system_params("platform_trolley")
    doc0 = json.loads((ROOT / "models" / "nominal" / "model.json").read_text())
    rng = random.Random(SEED + 5)
    paths = [
        ("spec", "n_f"),
        ("spec", "dt_s"),
        ("spec", "wheelbase_m"),
        ("spec", "hidden"),
        ("spec", "activation"),
        ("spec", "horizon"),
        ("normalisation", "frame_mean"),
        ("normalisation", "out_std"),
        ("weights", "sha256"),
        ("weights", "file"),
        ("format_version",),
        ("spec",),
    ]
    for i in range(60):
        d = tmp_path / f"m{i}"
        shutil.copytree(ROOT / "models" / "nominal", d)
        doc = copy.deepcopy(doc0)
        for _ in range(rng.randint(1, 2)):
            _set(doc, rng.choice(paths), weird(rng))
        (d / "model.json").write_text(json.dumps(doc, default=str))

        def load(d=d):
            load_nominal(d)
            check_checkpoint_robot(d, params)

        expect_clean(load, (CheckpointError,), f"checkpoint case {i}: {json.dumps(doc['spec'], default=str)[:200]}")


def test_fuzz_import_mcap_flags(tmp_path: Path, capsys) -> None:
    from test_recording_synth import PARAMS, RUN_INFO, play, synthetic_run

    from datagen import mcap_import
    from nav.recording import McapRecorder

    bag = tmp_path / "run.mcap"
    _, events = synthetic_run(30, scans=False, plans=False)
    play(events, McapRecorder(bag, PARAMS, run_info=RUN_INFO))
    rng = random.Random(SEED + 6)
    flags = {
        "--trailer": ["nope", "storage_box", "platform_trolley", ""],
        "--payload": ["-3", "1e9", "nan", "10"],
        "--friction": ["-1", "0", "0.8", "3", "inf"],
        "--terrain": ["flat", "lava"],
        "--seed": ["-1", "7", "x"],
        "--dt": ["0", "-0.1", "nan", "0.1", "1e9"],
        "--max-gap": ["0", "-1", "0.5"],
        "--topics": ["odom", "nope=/x", "odom=/nothing"],
        "--params-json": [str(tmp_path / "none.json")],
    }
    out = tmp_path / "x.h5"
    for _i in range(40):
        argv = [str(bag), "--out", str(out), "--overwrite"]
        for f in rng.sample(list(flags), rng.randint(1, 3)):
            argv += [f, rng.choice(flags[f])]

        def run(argv=argv):
            try:
                return mcap_import.main(argv)
            except SystemExit as exc:  # argparse: one line on stderr, status 2
                return exc.code

        with hang_guard(f"import-mcap {argv}"):
            rc = run()
        err = capsys.readouterr().err
        assert "Traceback" not in err
        if rc != 0:
            assert rc == 2 and len(err.strip().splitlines()) == 1, (argv, err)
            assert not out.exists(), argv
        out.unlink(missing_ok=True)
        assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mcap"], argv


# ------------------------------------------------------------------------------ CLI subprocesses

CLI_CASES: list[list[str]] = [
    ["-m", "nav", "run", "{bin}", "--out", "{tmp}/r"],
    ["-m", "nav", "run", "{scn}", "--out", "{tmp}/file"],
    ["-m", "nav", "run", "{scn}", "--out", "{tmp}/r", "--model", "{tmp}"],
    ["-m", "nav", "replay", "{tmp}/none.mcap"],
    ["-m", "datagen", "--out", "{tmp}/d.h5", "--payloads", "1e400", "--no-progress"],
    ["-m", "datagen", "--out", "{tmp}", "--no-progress"],
    ["-m", "datagen", "import-mcap", "{bin}", "--out", "{tmp}/d.h5"],
    [
        "-m",
        "training",
        "eval",
        "--model",
        "{model}",
        "--data",
        "{tmp}/file",
        "--out",
        "{tmp}/e.json",
        "--horizon",
        "-4",
    ],
    ["-m", "training", "--data", "{bin}", "--out", "{tmp}/m", "--n-f", "x"],
    ["-m", "twin", "info", "--trailer", "platform_trolley", "--payload", "nan"],
    ["-m", "experiments", "--model", "{tmp}", "--out", "{tmp}/rep", "--workers", "0"],
]


@pytest.mark.parametrize("case", range(len(CLI_CASES)))
def test_fuzz_cli_subprocesses(tmp_path: Path, case: int) -> None:
    (tmp_path / "file").write_text("a file, not a folder\n")
    (tmp_path / "bin.toml").write_bytes(bytes(range(256)) * 4)
    scn = tmp_path / "s.toml"
    scn.write_text((ROOT / "scenarios" / "ci_short.toml").read_text())
    before = sorted(p.name for p in tmp_path.iterdir())
    argv = [
        a.format(tmp=tmp_path, bin=tmp_path / "bin.toml", scn=scn, model=ROOT / "models" / "nominal")
        for a in CLI_CASES[case]
    ]
    r = subprocess.run(
        [sys.executable, *argv],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
        env={**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"},
    )
    assert r.returncode == 2, (argv, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, (argv, r.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == before, argv  # nothing written (no MUJOCO_LOG.TXT)
