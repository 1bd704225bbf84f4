"""One regression test per reliability defect (docs/reliability.md): interruption never keeps a cut-off
recording, absurd input is refused with one line, mismatched files never pass silently.

Each test failed on the code before the fix. The fault-injection file (test_fault_injection.py)
covers the signals against every long-running command as subprocesses; this file pins each
defect at the library level where that is possible (fast, no MPC code generation).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
MODEL = ROOT / "models" / "nominal"


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")]), "OMP_NUM_THREADS": "1"}


def _run(args: list[str], cwd: Path | None = None, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run([PY, *map(str, args)], capture_output=True, text=True, env=_env(), cwd=cwd, timeout=timeout)


def _default_signals() -> None:
    """In the child before exec: SIGINT at its default, so Python installs its Ctrl-C handler even
    when the test run itself was started as a background job (which ignores SIGINT)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _one_line(text: str) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one line, got:\n{text}"
    assert "Traceback" not in text
    return lines[0]


def _tmp_files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.name.endswith(".tmp"))


# ------------------------------------------------------------------ items 1 and 2: nav run interrupted

# A run against the kinematic stand-ins (tests/test_closed_loop_logic.py) with the real MCAP
# recorder, stopped by a signal the robot adapter sends to its own process at tick 5.
_NAV_CHILD = textwrap.dedent("""
    import json, os, signal, sys
    from pathlib import Path
    from test_closed_loop_logic import KinematicIO, StandInStack, _scenario
    from nav.loop import run_scenario
    from ttutil.shutdown import Interrupted

    out, signum = Path(sys.argv[1]), int(sys.argv[2])

    class SignalledIO(KinematicIO):
        ticks = 0
        def send(self, cmd):
            self.ticks += 1
            if self.ticks == 5:
                os.kill(os.getpid(), signum)
            return super().send(cmd)
        def close(self):
            Path(sys.argv[1], "robot_closed").write_text("yes")

    io = SignalledIO()
    try:
        run_scenario(_scenario(goal=(30.0, 0.0)), out, "unused", io=io, stack=StandInStack())
    except Interrupted as exc:
        print(exc.message(), file=sys.stderr)
        sys.exit(exc.exit_code)
    sys.exit(0)
""")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_nav_run_keeps_a_partial_bag_and_the_earlier_run_intact(
    tmp_path: Path, sig: signal.Signals
) -> None:
    out = tmp_path / "run"
    out.mkdir()
    earlier = {"run.mcap": b"an earlier complete bag", "result.json": b'{"success": true}\n', "config.json": b"{}\n"}
    for name, data in earlier.items():
        (out / name).write_bytes(data)
    r = subprocess.run(
        [PY, "-c", _NAV_CHILD, str(out), str(int(sig))],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=120,
        preexec_fn=_default_signals,
    )
    assert r.returncode == 128 + int(sig), r.stderr
    assert _one_line(r.stderr) == f"interrupted by {sig.name}"
    # item 1: no cut-off bag renamed into place as run.mcap: the bag so far is run.partial.mcap;
    # item 2: no temp file, result.json, robot closed
    assert not (out / "run.mcap").exists()
    assert _tmp_files(out) == []
    assert (out / "robot_closed").read_text() == "yes"
    res = json.loads((out / "result.json").read_text())
    assert res["failure_reason"] == "interrupted" and res["success"] is False
    assert res["error"] == f"interrupted by {sig.name}" and "mcap" not in res["outputs"]
    assert res["outputs"]["partial_mcap"] == str(out / "run.partial.mcap")
    from ros2wire.mcap_read import iter_bag

    n_cmd = sum(1 for m in iter_bag(out / "run.partial.mcap") if m.topic == "/cmd_ackermann")
    assert n_cmd >= 4  # the ticks before the signal, readable (a finished MCAP with its summary)
    assert res["ticks"] >= 4
    # the earlier run is kept, byte for byte and together
    assert res["previous_run"] == str(out / "previous")
    for name, data in earlier.items():
        assert (out / "previous" / name).read_bytes() == data


def test_completed_run_replaces_the_set_and_leaves_no_stale_view(tmp_path: Path) -> None:
    """The earlier run's run.rrd and run.partial.mcap (its result.json lists them) go, and the new
    result.json says so; a run.rrd no run wrote (nav replay's) is never deleted."""
    from test_closed_loop_logic import KinematicIO, StandInStack, _scenario

    from nav.loop import run_scenario

    (tmp_path / "run.rrd").write_bytes(b"an earlier run's Rerun view")
    (tmp_path / "run.partial.mcap").write_bytes(b"an earlier run's partial bag")
    earlier = {"rrd": str(tmp_path / "run.rrd"), "partial_mcap": str(tmp_path / "run.partial.mcap")}
    (tmp_path / "result.json").write_text(json.dumps({"scenario": "x", "outputs": earlier}))
    io = KinematicIO()
    res = run_scenario(_scenario(), tmp_path, "unused", io=io, stack=StandInStack())
    assert res["success"] and io.closed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["config.json", "result.json", "run.mcap"]
    assert sorted(res["removed"]) == sorted(earlier.values())
    assert json.loads((tmp_path / "result.json").read_text())["removed"] == res["removed"]

    (tmp_path / "run.rrd").write_bytes(b"made by nav replay")  # not in the latest result.json
    res = run_scenario(_scenario(), tmp_path, "unused", io=KinematicIO(), stack=StandInStack())
    assert (tmp_path / "run.rrd").read_bytes() == b"made by nav replay" and "removed" not in res


def test_unusable_output_folder_is_refused_before_any_work(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Item 10: an unwritable folder was reported as "result.json records it" after the run."""
    from test_closed_loop_logic import KinematicIO, StandInStack, _scenario

    from nav.loop import run_scenario
    from ttutil.outpath import OutputPathError

    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, m: False if Path(p) == ro else real(p, m))
    io = KinematicIO()
    with pytest.raises(OutputPathError, match=f"folder {ro} is not writable"):
        run_scenario(_scenario(), ro, "unused", io=io, stack=StandInStack())
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputPathError, match="not a folder"):
        run_scenario(_scenario(), tmp_path / "f", "unused", io=KinematicIO(), stack=StandInStack())
    assert list(ro.iterdir()) == []


# ------------------------------------------------------------------ item 3: payload bounds, hangs


def test_absurd_payload_is_refused_with_one_line_and_no_mujoco_log(tmp_path: Path) -> None:
    r = _run(["-m", "twin", "info", "--trailer", "platform_trolley", "--payload", "1e12"], cwd=tmp_path)
    assert r.returncode == 2
    assert "payload_kg = 1000000000000.0 is outside [0, 300] kg" in _one_line(r.stderr)
    assert list(tmp_path.iterdir()) == []  # no MUJOCO_LOG.TXT


def test_datagen_refuses_a_payload_it_cannot_simulate(tmp_path: Path) -> None:
    out = tmp_path / "d.h5"
    r = _run(
        ["-m", "datagen", "--out", out, "--payloads", "1e9", "--trajectories", "1", "--steps", "50", "--no-progress"],
        cwd=tmp_path,
    )
    assert r.returncode == 2 and "is outside [0, 300] kg (the twin's plausibility bound" in _one_line(r.stderr)
    assert list(tmp_path.iterdir()) == []


def test_scenario_with_an_absurd_payload_is_refused_at_load(tmp_path: Path) -> None:
    """A 3 s scenario with a huge payload used to run for minutes (MuJoCo kept resetting the twin)."""
    from nav.scenario import ScenarioError, load_scenario

    for payload in ("1e12", "500.0"):
        needle = rf"payload_kg = {float(payload)!r} is outside \[0, 300\] kg"
        p = tmp_path / "s.toml"
        p.write_text(
            (ROOT / "scenarios" / "ci_short.toml").read_text().replace("payload_kg = 5.0", f"payload_kg = {payload}")
        )
        with pytest.raises(ScenarioError, match=needle):
            load_scenario(p)


def test_twin_stops_instead_of_letting_mujoco_reset_its_clock() -> None:
    """A model pushed past the bounds in code (not through TwinConfig) must fail, not loop forever
    with the simulation time jumping back to 0."""
    import mujoco

    from twin.compose import apply_payload
    from twin.config import TwinConfig
    from twin.errors import TwinDivergedError
    from twin.sim import Twin

    tw = Twin(TwinConfig(trailer="platform_trolley", lidar=False))
    apply_payload(tw.model, tw.ids, 1e12, (0.0, 0.0))
    mujoco.mj_setConst(tw.model, tw.data)
    with pytest.raises(TwinDivergedError, match="diverged"):
        tw.reset()
        t_prev = tw.time_s
        for _ in range(200):
            tw.step(0.8, 0.2)
            assert tw.time_s > t_prev  # never backwards
            t_prev = tw.time_s


@pytest.mark.parametrize("trailer", ["platform_trolley", "luggage_cart"])
def test_heaviest_allowed_payload_still_simulates(trailer: str) -> None:
    """At its rating (the luggage cart's is the heaviest, the trolley's the heaviest per kg of trailer)."""
    from twin.config import PAYLOAD_MAX_KG, TwinConfig
    from twin.sim import Twin
    from twin.trailers import rated_payload_kg

    rated = rated_payload_kg(trailer)
    assert rated <= PAYLOAD_MAX_KG
    tw = Twin(TwinConfig(trailer=trailer, payload_kg=rated, lidar=False))
    for _ in range(30):
        obs = tw.step(0.8, 0.3)
    assert np.all(np.isfinite(obs.state)) and abs(tw.time_s - 3.0) < 1e-6


# ------------------------------------------------------------------ item 4: --overwrite and special files


def test_overwrite_never_replaces_a_device_or_fifo(tmp_path: Path) -> None:
    from datagen.io import check_writable
    from ttutil.outpath import OutputPathError

    with pytest.raises(OutputPathError, match="character device"):
        check_writable("/dev/null", overwrite=True)
    fifo = tmp_path / "pipe.h5"
    os.mkfifo(fifo)
    r = _run(
        ["-m", "datagen", "--out", fifo, "--overwrite", "--trajectories", "1", "--steps", "50", "--no-progress"],
        cwd=tmp_path,
    )
    assert r.returncode == 2 and "FIFO" in _one_line(r.stderr)
    assert fifo.is_fifo() and sorted(p.name for p in tmp_path.iterdir()) == ["pipe.h5"]


# ------------------------------------------------------------------ item 5: import-mcap keeps the bag's word


@pytest.fixture(scope="module")
def trolley_bag(tmp_path_factory) -> Path:
    from test_recording_synth import PARAMS, RUN_INFO, play, synthetic_run

    from nav.recording import McapRecorder

    d = tmp_path_factory.mktemp("bag")
    _, events = synthetic_run(50, scans=False, plans=False)
    play(events, McapRecorder(d / "run.mcap", PARAMS, run_info=RUN_INFO))
    return d / "run.mcap"


@pytest.mark.parametrize(
    "flags, needle",
    [
        (["--friction", "-1"], "--friction must be in (0, 2]"),
        (["--payload", "-3"], "--payload = -3.0 is outside [0, 300] kg"),
        (["--trailer", "storage_box"], "says trailer platform_trolley; --trailer storage_box contradicts it"),
        (["--trailer", "nope"], "unknown trailer 'nope'"),
        (["--friction", "0.5"], "says friction 0.8; --friction 0.5 contradicts it"),
        (["--payload", "3"], "says payload_kg 10; --payload 3 contradicts it"),
        (["--seed", "1"], "says seed 7; --seed 1 contradicts it"),
    ],
)
def test_import_flags_never_overwrite_the_bag_metadata(
    trolley_bag: Path, tmp_path: Path, capsys, flags, needle
) -> None:
    from datagen import mcap_import

    out = tmp_path / "x.h5"
    rc = mcap_import.main([str(trolley_bag), "--out", str(out), *flags])
    err = capsys.readouterr().err
    assert rc == 2 and needle in _one_line(err), err
    assert not out.exists()


def test_import_flags_that_agree_with_the_bag_are_accepted(trolley_bag: Path, tmp_path: Path, capsys) -> None:
    from datagen import mcap_import
    from datagen.io import read_dataset

    out = tmp_path / "x.h5"
    rc = mcap_import.main(
        [str(trolley_bag), "--out", str(out), "--trailer", "platform_trolley", "--friction", "0.8", "--payload", "10"]
    )
    assert rc == 0, capsys.readouterr().err
    tr = read_dataset(out).trajectories[0]
    assert tr.attrs["trailer"] == "platform_trolley" and tr.attrs["payload_kg"] == 10.0


def test_dataset_reader_refuses_negative_labels_and_absurd_values(tmp_path: Path) -> None:
    """Items 5 and 10: negative friction/payload and 1e300 used to be read (RMSE inf/null, exit 0)."""
    import h5py

    from datagen.io import Dataset, DatasetError, Trajectory, read_dataset, write_dataset

    t = np.arange(20) * 0.1
    st = np.zeros((20, 5))
    attrs = {
        "trailer": "platform_trolley",
        "payload_kg": 5.0,
        "friction": 0.8,
        "terrain": "flat",
        "seed": 0,
        "wheelbase_m": 0.549,
        "l_fh_m": 0.35,
        "l_hr_m": 0.75,
    }
    tr = Trajectory(
        id="a", t=t, state=st, state_true=st, input=np.zeros((20, 2)), input_meas=np.zeros((20, 2)), attrs=attrs
    )
    path = write_dataset(tmp_path / "d.h5", Dataset(dt_s=0.1, config={}, trajectories=[tr]))
    for key, val, needle in (("friction", -1.0, "friction"), ("payload_kg", -3.0, "payload_kg")):
        bad = tmp_path / f"bad_{key}.h5"
        shutil.copy(path, bad)
        with h5py.File(bad, "r+") as f:
            f["trajectories/a"].attrs[key] = val
        with pytest.raises(DatasetError, match=needle):
            read_dataset(bad)
    bad = tmp_path / "huge.h5"
    shutil.copy(path, bad)
    with h5py.File(bad, "r+") as f:
        f["trajectories/a/state"][3, 4] = 1e300
    with pytest.raises(DatasetError, match="magnitude 1e"):
        read_dataset(bad)


# ------------------------------------------------------------------ item 6: checkpoint for another robot


def _edited_model(tmp_path: Path, **spec) -> Path:
    d = tmp_path / "model"
    shutil.copytree(MODEL, d)
    doc = json.loads((d / "model.json").read_text())
    doc["spec"].update(spec)
    (d / "model.json").write_text(json.dumps(doc))
    return d


@pytest.mark.parametrize(
    "spec, needle",
    [
        ({"dt_s": 0.05}, "made for dt_s 0.05 s, the robot (platform_trolley) runs at 0.1 s"),
        ({"wheelbase_m": 5.0}, "made for a wheelbase of 5 m, the robot (platform_trolley) has 0.549 m"),
    ],
)
def test_checkpoint_for_another_robot_is_refused(tmp_path: Path, spec: dict, needle: str) -> None:
    from training.compat import IncompatibleModelError, check_checkpoint_robot
    from twin.params import system_params

    model = _edited_model(tmp_path, **spec)
    with pytest.raises(IncompatibleModelError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        check_checkpoint_robot(model, system_params("platform_trolley"))
    check_checkpoint_robot(MODEL, system_params("platform_trolley"))  # the shipped one fits


def test_nav_run_refuses_another_robots_checkpoint_before_writing(tmp_path: Path) -> None:
    model = _edited_model(tmp_path, wheelbase_m=5.0)
    out = tmp_path / "run"
    r = _run(["-m", "nav", "run", ROOT / "scenarios" / "ci_short.toml", "--out", out, "--model", model, "--quiet"])
    assert r.returncode == 2, r.stderr
    assert "made for a wheelbase of 5 m" in _one_line(r.stderr)
    assert not out.exists() or list(out.iterdir()) == []


def test_training_eval_refuses_a_dataset_of_another_vehicle(tmp_path: Path) -> None:
    from datagen.io import Dataset, Trajectory, write_dataset
    from training.compat import IncompatibleModelError
    from training.evaluate import evaluate_checkpoint

    n = 60
    t = np.arange(n) * 0.1
    st = np.zeros((n, 5))
    attrs = {
        "trailer": "platform_trolley",
        "payload_kg": 0.0,
        "friction": 0.8,
        "terrain": "flat",
        "seed": 0,
        "wheelbase_m": 5.0,
        "l_fh_m": 0.35,
        "l_hr_m": 0.75,
    }
    tr = Trajectory(
        id="a", t=t, state=st, state_true=st, input=np.zeros((n, 2)), input_meas=np.zeros((n, 2)), attrs=attrs
    )
    data = write_dataset(tmp_path / "d.h5", Dataset(dt_s=0.1, config={}, trajectories=[tr]))
    with pytest.raises(IncompatibleModelError, match="wheelbase of 0.549 m, the dataset .* has 5 m"):
        evaluate_checkpoint(MODEL, data)


# ------------------------------------------------------------------ item 7: training --out EXISTING


def test_training_refuses_to_replace_a_checkpoint_without_overwrite(tmp_path: Path) -> None:
    model = tmp_path / "nominal"
    shutil.copytree(MODEL, model)
    before = {p.name: p.read_bytes() for p in model.iterdir()}
    r = _run(["-m", "training", "--data", tmp_path / "missing.h5", "--out", model])
    assert r.returncode == 2
    assert "already holds a checkpoint; pass --overwrite" in _one_line(r.stderr)
    assert {p.name: p.read_bytes() for p in model.iterdir()} == before


def test_make_train_replaces_the_shipped_model_on_purpose() -> None:
    line = next(ln for ln in (ROOT / "Makefile").read_text().splitlines() if "-m training" in ln)
    assert "--out models/nominal" in line and "--overwrite" in line


# ------------------------------------------------------------------ item 8: one line, not a traceback


def test_binary_or_non_utf8_scenario_is_one_line(tmp_path: Path) -> None:
    from nav.scenario import ScenarioError, load_scenario

    for name, data in (("bin.toml", bytes(range(256))), ("latin1.toml", 'name = "caf\xe9"\n'.encode("latin-1"))):
        p = tmp_path / name
        p.write_bytes(data)
        with pytest.raises(ScenarioError, match=f"{name}: not (UTF-8 text|valid TOML)"):
            load_scenario(p)


def test_training_eval_horizon_zero_is_refused_and_writes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "eval.json"
    r = _run(["-m", "training", "eval", "--model", MODEL, "--data", tmp_path / "x.h5", "--out", out, "--horizon", "0"])
    assert r.returncode == 2 and "--horizon" in _one_line(r.stderr)
    assert not out.exists()


def test_experiments_out_existing_file_is_one_line(tmp_path: Path) -> None:
    f = tmp_path / "reports"
    f.write_text("not a folder")
    r = _run(["-m", "experiments", "--model", MODEL, "--out", f, "--reduced"])
    assert r.returncode == 2 and "not a folder" in _one_line(r.stderr)
    assert f.read_text() == "not a folder"


def test_datagen_absurd_steps_is_refused_before_allocating(tmp_path: Path) -> None:
    r = _run(["-m", "datagen", "--out", tmp_path / "d.h5", "--steps", "100000000000", "--no-progress"])
    assert r.returncode == 2 and "steps must be <= 36000" in _one_line(r.stderr)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ item 9: [nav.*] overrides validated at load


@pytest.mark.parametrize(
    "table, needle",
    [
        ('[nav.loop]\nstall_s = "long"', "nav.loop.stall_s: must be a number, got 'long'"),
        ("[nav.loop]\nstall_s = -5.0", "nav.loop.stall_s: must be >= 0"),
        ("[nav.loop]\nmax_plan_failures = 2.5", "nav.loop.max_plan_failures: must be an integer"),
        ("[nav.mpc]\nd_safe_m = true", "nav.mpc.d_safe_m: must be a number"),
        ("[nav.planner]\nmax_expansions = -1", "nav.planner.max_expansions: must be >= 0"),
        ("[nav.perception]\nmap_size_xy_m = [1.0]", "nav.perception.map_size_xy_m: must be an array of 2"),
        ('[nav.mpc]\nsoft_strategy = "maybe"', "nav.mpc.soft_strategy: must be one of"),
    ],
)
def test_nav_overrides_are_checked_by_type_and_range_at_load(tmp_path: Path, table: str, needle: str) -> None:
    from nav.scenario import ScenarioError, load_scenario

    text = (ROOT / "scenarios" / "ci_short.toml").read_text() + "\n" + table + "\n"
    p = tmp_path / "s.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError, match=needle.replace("[", r"\[").replace("(", r"\(")):
        load_scenario(p)


# ------------------------------------------------------------------ item 10: the smaller ones


def test_walker_spawned_on_the_robot_is_refused(tmp_path: Path) -> None:
    from nav.scenario import ScenarioError, load_scenario

    p = tmp_path / "s.toml"
    p.write_text(
        textwrap.dedent("""
        trailer = "platform_trolley"
        start = { x = 0.0, y = 0.0, yaw = 0.0 }
        goal = { x = 10.0, y = 0.0 }
        [[dynamic]]
        r = 0.3
        speed = 0.5
        waypoints = [[0.2, 0.0], [5.0, 5.0]]
    """)
    )
    with pytest.raises(ScenarioError, match=r"dynamic\[0\]: its first waypoint \(0.2, 0\) puts it on the vehicle"):
        load_scenario(p)


def test_replay_of_a_bag_without_state_writes_nothing(tmp_path: Path) -> None:
    from test_recording_synth import PARAMS, RUN_INFO

    from nav.recording import McapRecorder
    from nav.recording.replay import main as replay_main

    bag = tmp_path / "empty.mcap"
    McapRecorder(bag, PARAMS, run_info=RUN_INFO).close()
    out = tmp_path / "v.rrd"
    assert replay_main([str(bag), "--out", str(out)]) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.mcap"]


def test_messages_name_the_real_path_not_the_temp_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import tempfile

    from ttutil.atomic import write_json_atomic
    from ttutil.outpath import OutputPathError

    def no_space(*a, **k):
        raise OSError(28, "No space left on device", str(tmp_path / ".x.json.abc.tmp"))

    monkeypatch.setattr(tempfile, "mkstemp", no_space)
    with pytest.raises(OutputPathError) as ei:
        write_json_atomic(tmp_path / "x.json", {})
    assert str(ei.value) == f"cannot write {tmp_path / 'x.json'}: No space left on device"


@pytest.mark.slow
def test_datagen_workers_exit_when_the_parent_is_killed(tmp_path: Path) -> None:
    import time

    p = subprocess.Popen(
        [PY, "-m", "datagen", "--out", tmp_path / "d.h5", "--trajectories", "8", "--steps", "3000", "--workers", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    assert p.stderr is not None
    kids: list[int] = []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(kids) < 2:
        time.sleep(0.2)
        kids = [int(c) for c in Path(f"/proc/{p.pid}/task/{p.pid}/children").read_text().split()]
    # the spawn context also starts a resource tracker: the pool's workers are the python children
    assert len(kids) >= 2, "datagen started no workers"
    time.sleep(1.0)
    p.kill()
    p.wait(timeout=30)
    from test_ttutil_reliability import _alive

    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.1)
    alive = [k for k in kids if _alive(k)]
    for k in alive:
        os.kill(k, signal.SIGKILL)
    assert not alive, f"workers {alive} kept running after datagen was killed"


def test_dataset_writer_errors_name_the_dataset_not_its_temp_file(tmp_path: Path, monkeypatch) -> None:
    import h5py

    import datagen.io as dio
    from ttutil.outpath import OutputPathError

    real = h5py.File

    def failing(name, mode="r", *a, **k):
        if mode == "w":
            raise OSError(28, "No space left on device", str(name))
        return real(name, mode, *a, **k)

    monkeypatch.setattr(dio.h5py, "File", failing)
    out = tmp_path / "d.h5"
    with pytest.raises(OutputPathError) as ei:
        dio.DatasetWriter(out, 0.1, {})
    assert str(ei.value) == f"cannot write {out}: No space left on device"
    assert list(tmp_path.iterdir()) == []
