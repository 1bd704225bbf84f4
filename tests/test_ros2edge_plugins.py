"""The ROS 2 edge is reached by entry point (ttutil.plugins): ``twin serve`` and ``nav run --robot
ros2`` find ``ros2edge`` without importing it, and say so in one line when it is missing. No DDS here."""

from __future__ import annotations

import importlib.metadata
import subprocess
import sys
from pathlib import Path

import pytest

import ttutil.plugins as plugins

REPO = Path(__file__).resolve().parents[1]


def test_the_checkout_declares_both_entry_points() -> None:
    commands = plugins.entry_points(plugins.COMMANDS)
    robots = plugins.entry_points(plugins.ROBOTS)
    assert commands["twin.serve"].value == "ros2edge.serve:main"
    assert robots["ros2"].value == "ros2edge.navrun:BACKEND"
    from ros2edge import navrun, serve

    assert commands["twin.serve"].load() is serve.main
    assert robots["ros2"].load() is navrun.BACKEND


def test_robot_registry() -> None:
    from nav.robots import TWIN, RobotBackend, RobotInputError, robot_backend, robot_names

    assert robot_names()[0] == TWIN and "ros2" in robot_names()
    backend = robot_backend("ros2")
    assert isinstance(backend, RobotBackend) and backend.name == "ros2"
    with pytest.raises(RobotInputError, match=r"--robot nope: unknown robot \(one of: twin, ros2\)"):
        robot_backend("nope")


def _missing(monkeypatch: pytest.MonkeyPatch, value: str | None) -> None:
    """Every entry point gone (value None) or pointing at a package that does not import."""

    def eps(group: str) -> dict[str, importlib.metadata.EntryPoint]:
        if value is None:
            return {}
        return {n: importlib.metadata.EntryPoint(n, value, group) for n in ("twin.serve", "ros2")}

    monkeypatch.setattr(plugins, "entry_points", eps)


@pytest.mark.parametrize("value", [None, "no_such_edge.serve:main"])
def test_twin_serve_without_the_edge_is_one_line(monkeypatch, capsys, value) -> None:
    from twin.__main__ import main

    _missing(monkeypatch, value)
    assert main(["serve", "scenarios/ci_short.toml"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("twin serve: ") and "not installed" in err[0], err


@pytest.mark.parametrize("value", [None, "no_such_edge.navrun:BACKEND"])
def test_nav_robot_ros2_without_the_edge_is_one_line(monkeypatch, capsys, tmp_path, value) -> None:
    from nav.__main__ import main

    _missing(monkeypatch, value)
    rc = main(["run", str(REPO / "scenarios" / "ci_short.toml"), "--out", str(tmp_path / "out"), "--robot", "ros2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("nav: --robot ros2: ") and "not installed" in err[0], err
    assert not (tmp_path / "out" / "result.json").exists()


def test_python_m_ros2edge() -> None:
    env = {"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"}
    ok = subprocess.run([sys.executable, "-m", "ros2edge", "--help"], env=env, capture_output=True, text=True)
    assert ok.returncode == 0 and "serve" in ok.stdout and "bench" in ok.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "ros2edge", "serve", "no_such.toml"], env=env, capture_output=True, text=True
    )
    lines = bad.stderr.strip().splitlines()
    assert bad.returncode == 2 and len(lines) == 1 and "no_such.toml" in lines[0], bad.stderr
