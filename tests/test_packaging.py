"""Packaging: the wheel carries every package, the MJCF assets, the shipped model and the scenarios,
and an unpacked wheel (the layout a non-editable ``pip install .`` leaves) finds them without the
source checkout. ``ttutil.resources`` picks the checkout's folders here and the installed ones there."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]
DATA_PACKAGES = {"twin.mjcf": "assets/mjcf", "twin.scenarios": "scenarios", "training.nominal_model": "models/nominal"}


def test_every_package_is_listed() -> None:
    """Packages are listed by hand (the data folders need package-dir); a new one must be added."""
    skip = {"tests", "docs", "build", ".venv"}
    found = {
        ".".join(p.parent.relative_to(REPO).parts)
        for p in REPO.rglob("__init__.py")
        if p.relative_to(REPO).parts[0] not in skip and not any(s.startswith(".") for s in p.relative_to(REPO).parts)
    }
    # the folders of assets/mjcf are data of twin.mjcf (package-data patterns), not packages: a new
    # trailer folder ships without an edit (test_wheel_carries_a_new_trailer_folder)
    data = set(DATA_PACKAGES) | {"ros2wire.resources"}
    listed = set(SETUPTOOLS["packages"])
    assert not [p for p in listed if p.startswith("twin.mjcf.")], "asset folders are package data, not packages"
    assert SETUPTOOLS.get("include-package-data") is False  # package-data alone says what ships
    missing = (found | data) - listed
    assert not missing, f"add to [tool.setuptools] packages in pyproject.toml: {sorted(missing)}"
    assert listed - found - data == set(), f"listed but not in the tree: {sorted(listed - found - data)}"
    assert SETUPTOOLS["package-dir"] == DATA_PACKAGES


def test_torch_is_pinned_once() -> None:
    deps = PYPROJECT["project"]["dependencies"]
    assert [d for d in deps if d.startswith("torch")] == ["torch==2.13.0"]
    assert "torch" not in (REPO / "Makefile").read_text()


def test_checkout_lookups() -> None:
    from training.paths import shipped_model_dir
    from twin.names import ASSETS_DIR
    from twin.scenario import load_scenario, shipped_scenarios_dir

    assert ASSETS_DIR == REPO / "assets" / "mjcf"
    assert shipped_model_dir() == REPO / "models" / "nominal"
    assert shipped_scenarios_dir() == REPO / "scenarios"
    assert load_scenario("demo").name == load_scenario(REPO / "scenarios" / "demo.toml").name


def test_unknown_bare_name_is_one_line() -> None:
    from twin.scenario import ScenarioError, load_scenario

    with pytest.raises(ScenarioError) as exc:
        load_scenario("no_such_course")
    msg = str(exc.value)
    assert "\n" not in msg and "no_such_course" in msg and "demo" in msg


def test_console_script_dispatch(capsys: pytest.CaptureFixture[str]) -> None:
    from trailer_twin.cli import main

    assert main(["--help"]) == 0
    assert "nav" in capsys.readouterr().out
    assert main(["nope"]) == 2
    assert "unknown part" in capsys.readouterr().err
    assert main(["twin", "info", "--trailer", "no_such_trailer"]) != 0


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    build = tmp_path_factory.mktemp("build")
    # --no-build-isolation: setuptools from this venv, no index needed; build dir outside the tree
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(REPO)],
        check=True,
        cwd=build,
        env={**os.environ, "PIP_NO_INDEX": "1"},
    )
    (whl,) = out.glob("trailer_twin-*.whl")
    return whl


@pytest.mark.slow
def test_wheel_carries_assets_model_scenarios_and_script(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    for pkg, src in DATA_PACKAGES.items():
        for f in (REPO / src).rglob("*"):
            if f.is_file() and f.suffix in (".xml", ".md", ".toml", ".json", ".npz"):
                want = "/".join([*pkg.split("."), *f.relative_to(REPO / src).parts])
                assert want in names, want
    assert "ros2wire/resources/cyclonedds-loopback.xml" in names
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    eps = zipfile.ZipFile(wheel).read(entry).decode()
    assert "trailer-twin = trailer_twin.cli:main" in eps
    # the ROS 2 edge, which twin and nav find by entry point (ttutil.plugins)
    assert "twin.serve = ros2edge.serve:main" in eps and "ros2 = ros2edge.navrun:BACKEND" in eps
    assert "ros2edge/serve.py" in names


@pytest.mark.slow
def test_unpacked_wheel_runs_outside_the_checkout(wheel: Path, tmp_path: Path) -> None:
    """The installed layout: twin composes from its package data, the shipped model and a shipped
    scenario load by name, all from a folder that is not the checkout."""
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    work = tmp_path / "elsewhere"
    work.mkdir()
    code = (
        "import json, twin.names, training.checkpoint as c, twin.scenario as s\n"
        "from twin.params import system_params\n"
        "from training.paths import shipped_model_dir\nm = c.load_nominal(shipped_model_dir())\n"
        "print(json.dumps({'assets': str(twin.names.ASSETS_DIR), 'model': str(shipped_model_dir()),\n"
        "  'scenarios': str(s.shipped_scenarios_dir()), 'demo': s.load_scenario('demo').name,\n"
        "  'l_hr_m': system_params('flight_case').l_hr_m, 'n_f': m.n_f}))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(site)
    proc = subprocess.run([sys.executable, "-c", code], cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    import json

    got = json.loads(proc.stdout.strip().splitlines()[-1])
    for key in ("assets", "model", "scenarios"):
        assert Path(got[key]).is_relative_to(site), (key, got[key])
    assert got["demo"] == "demo" and got["l_hr_m"] > 0 and got["n_f"] == 3


@pytest.mark.slow
def test_wheel_carries_a_new_trailer_folder(tmp_path: Path) -> None:
    """A trailer folder made by ``twin new-trailer`` in a copy of the source ships in the wheel built from it,
    with no edit to pyproject.toml (the asset folders are package data by pattern), and the unpacked wheel
    lists it among its trailers."""
    src = tmp_path / "src"
    files = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    for rel in files:
        if (REPO / rel).is_file():
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / rel, src / rel)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "TRAILER_TWIN_TRAILERS")}
    new = subprocess.run(
        [sys.executable, "-m", "twin", "new-trailer", "yard_cart", "--like", "platform_trolley"],
        cwd=src,
        env={**env, "PYTHONPATH": str(src)},
        capture_output=True,
        text=True,
    )
    assert new.returncode == 0 and (src / "assets" / "mjcf" / "yard_cart" / "yard_cart.xml").is_file(), new.stderr
    out = tmp_path / "wheel"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(src)],
        check=True,
        cwd=tmp_path,
        env={**env, "PIP_NO_INDEX": "1"},
    )
    (whl,) = out.glob("trailer_twin-*.whl")
    names = set(zipfile.ZipFile(whl).namelist())
    assert {"twin/mjcf/yard_cart/yard_cart.xml", "twin/mjcf/yard_cart/README.md"} <= names
    site = tmp_path / "site"
    zipfile.ZipFile(whl).extractall(site)
    code = "import twin, twin.trailers; print(twin.TRAILERS, twin.trailers.trailer_file('yard_cart'))"
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env={**env, "PYTHONPATH": str(site)}, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    assert "'yard_cart'" in proc.stdout and str(site) in proc.stdout
