"""datagen end to end: rollouts in the twin, determinism across workers, kinematics, CLI, signals."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from datagen import rollout as rollout_mod
from datagen.config import DatagenConfig, DatagenConfigError
from datagen.excitation import MANOEUVRES, ExcitationConfig
from datagen.generate import generate_dataset
from datagen.io import read_dataset
from twin.state import INPUT_DIM, IPSI, IV, IX, IY, STATE_DIM, hitch_angle

REPO = Path(__file__).resolve().parent.parent
FIELDS = ("t", "state", "state_true", "input", "input_meas")
SMALL = dict(trajectories=3, steps=80, seed=5)


def _cli(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.run(
        [sys.executable, "-m", "datagen", *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dg") / "w1.h5"
    return generate_dataset(DatagenConfig(**SMALL), out, workers=1, progress=False)


def test_workers_give_identical_arrays(small_dataset: Path, tmp_path: Path) -> None:
    two = generate_dataset(DatagenConfig(**SMALL), tmp_path / "w2.h5", workers=2, progress=False)
    a, b = read_dataset(small_dataset), read_dataset(two)
    assert a.ids() == b.ids() and len(a) == SMALL["trajectories"]
    for ta, tb in zip(a, b, strict=False):
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(ta, name), getattr(tb, name), err_msg=f"{ta.id} {name}")
        assert ta.attrs == tb.attrs
    # another seed gives other data
    c = generate_dataset(
        DatagenConfig(**{**SMALL, "seed": 6, "trajectories": 1}), tmp_path / "s6.h5", workers=1, progress=False
    )
    assert not np.array_equal(read_dataset(c).trajectories[0].input, a.trajectories[0].input)


def test_dataset_contents_and_randomisation(small_dataset: Path) -> None:
    ds = read_dataset(small_dataset)
    cfg = DatagenConfig.from_dict(ds.config)  # the resolved config regenerates the dataset
    assert cfg == DatagenConfig(**SMALL)
    assert ds.dt_s == pytest.approx(cfg.control_dt_s)
    trailers = [tr.attrs["trailer"] for tr in ds]
    assert trailers == ["platform_trolley", "flight_case", "platform_trolley"]  # grid, alternating
    for tr in ds:
        assert len(tr) == SMALL["steps"]
        np.testing.assert_allclose(np.diff(tr.t), ds.dt_s, atol=1e-9)
        lo, hi = cfg.randomisation.friction_range
        assert lo <= tr.attrs["friction"] <= hi
        assert tr.attrs["terrain"] in cfg.randomisation.terrains
        assert tr.attrs["wheelbase_m"] > 0 and tr.attrs["l_hr_m"] > 0
        assert not tr.attrs["cut"] and tr.attrs["attempts"] == 1
        # the vehicle drove: commands within the operator's limits, and the wheels followed
        assert tr.input[:, IV].max() > 0.2 and tr.input[:, IV].min() >= 0.0
        assert np.abs(tr.input_meas[-20:, IV] - tr.input[-21:-1, IV]).mean() < 0.2
    assert len({tr.attrs["seed"] for tr in ds}) == len(ds)
    assert "coverage" in ds.attrs and ds.attrs["coverage"]["steps"] == ds.n_steps_total


def test_root_config_regenerates_the_dataset(small_dataset: Path, tmp_path: Path) -> None:
    """`--config` with a dataset's root config JSON rebuilds it bit for bit (CLI in-process)."""
    import json

    from datagen.cli import main

    cfg_json = tmp_path / "cfg.json"
    cfg_json.write_text(json.dumps(read_dataset(small_dataset).config))
    out = tmp_path / "again.h5"
    assert main(["--out", str(out), "--config", str(cfg_json), "--workers", "2", "--no-progress"]) == 0
    a, b = read_dataset(small_dataset), read_dataset(out)
    assert a.config == b.config and a.ids() == b.ids()
    for ta, tb in zip(a, b, strict=False):
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(ta, name), getattr(tb, name))
    # a flag given on the command line overrides the file
    short = tmp_path / "short.h5"
    assert main(["--out", str(short), "--config", str(cfg_json), "--trajectories", "1", "--no-progress"]) == 0
    c = read_dataset(short)
    assert len(c) == 1 and c.config["steps"] == a.config["steps"]
    np.testing.assert_array_equal(c.trajectories[0].state, a.trajectories[0].state)


def test_recorded_motion_obeys_vehicle_kinematics(small_dataset: Path) -> None:
    """x_f advances by v e_psi dt (rear axle centre, no lateral slip), from the recorded data alone."""
    ds = read_dataset(small_dataset)
    dt = ds.dt_s
    errs, steps = [], []
    for tr in ds:
        s, v = tr.state_true, tr.input_meas[:, IV]
        dp = np.diff(s[:, [IX, IY]], axis=0)
        psi_mid = 0.5 * (s[:-1, IPSI] + s[1:, IPSI])  # midpoint rule over the tick
        v_mid = 0.5 * (v[:-1] + v[1:])
        pred = dt * v_mid[:, None] * np.stack([np.cos(psi_mid), np.sin(psi_mid)], axis=1)
        errs.append(np.linalg.norm(dp - pred, axis=1))
        steps.append(np.linalg.norm(dp, axis=1))
    err, step = np.concatenate(errs), np.concatenate(steps)
    moving = step > 0.02
    assert moving.mean() > 0.5
    # within a few % of the step (speed changes inside a tick, wheel-speed noise); a heading error
    # of 0.3 rad alone would give 30 %
    assert np.median(err[moving] / step[moving]) < 0.03, np.median(err[moving] / step[moving])
    assert np.percentile(err, 95) < 0.05 * np.percentile(step, 95) + 0.005
    # the measured (noisy) state follows the same motion within the pose noise
    for tr in ds:
        noise = tr.attrs["noise"]["pose_xy_m"]
        d = np.linalg.norm(tr.state[:, [IX, IY]] - tr.state_true[:, [IX, IY]], axis=1)
        assert np.median(d) < 6 * noise + 0.05


def test_jackknife_in_the_twin_is_cut_and_recorded(tmp_path: Path) -> None:
    """Without the operator's hitch guard, full-lock cruising folds the trailer onto its stop."""
    reckless = ExcitationConfig(
        manoeuvre_weights=tuple(1.0 if m == "cruise" else 0.0 for m in MANOEUVRES),
        straight_probability=0.0,
        steer_fraction_max=1.0,
        speed_min_m_s=0.8,
        hitch_guard_fraction=1.0,
        hitch_counter_fraction=1.0,
        lat_accel_max_m_s2=5.0,
        yaw_rate_max_rad_s=5.0,
    )
    cfg = DatagenConfig(
        trajectories=4,
        steps=250,
        seed=1,
        payloads_kg=(20.0,),
        excitation=reckless,
        max_attempts=1,
        min_keep_fraction=0.2,
        cut_margin_s=2.0,
    )
    ds = read_dataset(generate_dataset(cfg, tmp_path / "jk.h5", workers=1, progress=False))
    events = ds.attrs["events"]
    assert events and all(e["reason"] == "jackknife" for e in events), events
    margin = int(round(cfg.cut_margin_s / cfg.control_dt_s))
    kept = {tr.id: tr for tr in ds}
    for e in events:
        if e["action"] == "cut":
            tr = kept[e["id"]]
            assert tr.attrs["cut"] and tr.attrs["cut_reason"] == "jackknife"
            assert len(tr) == e["step"] - margin == tr.attrs["cut_event_step"] - margin
        else:
            assert e["action"] == "discard" and e["id"] in ds.attrs["dropped"] and e["id"] not in kept
    # what reaches training stays clear of the mechanical stop
    for tr in ds:
        assert np.abs(hitch_angle(tr.state_true)).max() < tr.attrs["hitch_limit_rad"] - 0.02


def test_cut_regenerate_and_drop_logic(monkeypatch) -> None:
    """A jackknife late in an attempt is cut; an early one is regenerated; all-early keeps the longest."""
    cfg = DatagenConfig(
        trajectories=1, steps=100, max_attempts=3, cut_margin_s=1.0, min_keep_fraction=0.5, min_keep_steps=20
    )
    plan: dict[int, int | None] = {}

    def fake_rollout(cfg_, spec, attempt):
        n_evt = plan[attempt]
        n = cfg_.steps if n_evt is None else n_evt
        arrays = {
            k: np.zeros((cfg_.steps,) + shp)
            for k, shp in (
                ("state", (STATE_DIM,)),
                ("state_true", (STATE_DIM,)),
                ("input", (INPUT_DIM,)),
                ("input_meas", (INPUT_DIM,)),
            )
        }
        arrays["t"] = np.arange(cfg_.steps) * cfg_.control_dt_s
        evt = None if n_evt is None else rollout_mod.Event(attempt, n_evt, "jackknife", "test")
        return rollout_mod._Attempt(
            arrays, n, evt, {"seed": 10 + attempt, "attempt": attempt, "wheelbase_m": 0.5, "l_fh_m": 0.3, "l_hr_m": 0.6}
        )

    monkeypatch.setattr(rollout_mod, "_rollout", fake_rollout)
    plan.update({0: 80})
    r = rollout_mod.generate_trajectory(cfg, 0)
    assert len(r.trajectory) == 70 and r.trajectory.attrs["cut"] and r.trajectory.attrs["cut_reason"] == "jackknife"
    assert [e.action for e in r.events] == ["cut"]
    plan.update({0: 30, 1: None})
    r = rollout_mod.generate_trajectory(cfg, 0)
    assert len(r.trajectory) == 100 and not r.trajectory.attrs["cut"] and r.trajectory.attrs["seed"] == 11
    assert [e.action for e in r.events] == ["regenerate"] and r.trajectory.attrs["attempts"] == 2
    plan.update({0: 35, 1: 45, 2: 25})
    r = rollout_mod.generate_trajectory(cfg, 0)
    assert len(r.trajectory) == 35 and r.trajectory.attrs["attempt"] == 1 and r.trajectory.attrs["cut"]
    assert [e.action for e in r.events] == ["regenerate", "cut", "discard"]
    plan.update({0: 15, 1: 12, 2: 5})
    assert rollout_mod.generate_trajectory(cfg, 0).trajectory is None


def test_config_refuses_bad_values() -> None:
    with pytest.raises(DatagenConfigError, match="unknown trailer 'bogus'; valid: [a-z_, ]*platform_trolley"):
        DatagenConfig(trailers=("bogus",))
    with pytest.raises(DatagenConfigError, match="steps must be a positive integer"):
        DatagenConfig(steps=0)
    with pytest.raises(DatagenConfigError, match="payload"):
        DatagenConfig(payloads_kg=(-1.0,))


def test_cli_prints_coverage(tmp_path: Path) -> None:
    out = tmp_path / "c.h5"
    r = _cli(
        "--out",
        str(out),
        "--trajectories",
        "2",
        "--steps",
        "40",
        "--trailers",
        "flight_case",
        "--payloads",
        "0,20",
        "--seed",
        "1",
        "--workers",
        "1",
        "--no-progress",
    )
    assert r.returncode == 0, r.stderr
    for needle in (
        "coverage: 2 trajectories",
        "hitch angle theta [deg]",
        "trailer yaw rate [rad/s]",
        "speed measured [m/s]",
        f"wrote {out}",
    ):
        assert needle in r.stdout, r.stdout
    assert [tr.attrs["payload_kg"] for tr in read_dataset(out)] == [0.0, 20.0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.h5"]


@pytest.mark.parametrize(
    "case, args, pattern",
    [
        ("unknown trailer", ["--trailers", "platform_trolley,hovercraft"], "unknown trailer 'hovercraft'"),
        ("steps <= 0", ["--steps", "0"], "steps must be a positive integer"),
        ("negative steps", ["--steps", "-5"], "steps must be a positive integer"),
        ("bad payload", ["--payloads", "0,heavy"], "--payloads"),
        ("unwritable path", ["OUT=afile/sub/x.h5"], "cannot write"),
        ("existing file", ["OUT=existing.h5"], "already exists; pass --overwrite"),
        ("ray address, local backend", ["--ray-address", "127.0.0.1:6379"], "--ray-address needs --backend ray"),
        ("unknown backend", ["--backend", "spark"], "invalid choice: 'spark'"),
        (
            "unreachable ray cluster",
            ["--backend", "ray", "--ray-address", "127.0.0.1:1"],
            "cannot connect to the Ray cluster at 127.0.0.1:1",
        ),
    ],
)
def test_cli_bad_input_one_line_no_file(tmp_path: Path, case: str, args: list[str], pattern: str) -> None:
    (tmp_path / "afile").write_text("a regular file, not a folder")
    (tmp_path / "existing.h5").write_bytes(b"keep me")
    before = sorted(p.name for p in tmp_path.iterdir())
    out = str(tmp_path / "new.h5")
    if args[0].startswith("OUT="):
        out, args = str(tmp_path / args[0][4:]), []
    r = _cli("--out", out, "--trajectories", "2", "--steps", "20", *args, "--no-progress", timeout=60)
    assert r.returncode != 0, case
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("datagen: error:") and pattern in lines[0], r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert (tmp_path / "existing.h5").read_bytes() == b"keep me"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_mid_run_leaves_no_complete_file(tmp_path: Path, sig: signal.Signals) -> None:
    out = tmp_path / "big.h5"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "datagen",
            "--out",
            str(out),
            "--trajectories",
            "200",
            "--steps",
            "300",
            "--workers",
            "2",
            "--no-progress",
        ],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        # wait until it is mid-run: the temp file exists and trajectories are being written
        while time.monotonic() < deadline and proc.poll() is None:
            tmps = list(tmp_path.glob(".big.h5.*.tmp"))
            if tmps and tmps[0].stat().st_size > 50_000:
                break
            time.sleep(0.1)
        assert proc.poll() is None, "finished before the signal"
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode != 0
    assert "no dataset written" in err
    assert list(tmp_path.iterdir()) == [], list(tmp_path.iterdir())
