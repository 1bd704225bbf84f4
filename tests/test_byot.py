"""Bring your own trailer (docs/adding-a-trailer.md): ``python -m twin new-trailer`` writes a folder that every
command finds without an edit, ``check-trailer`` passes it (and fails a broken one, naming the check),
``render`` draws it headless. Generated trailers go to temporary folders (``--dir`` and
``$TRAILER_TWIN_TRAILERS``, or a temporary copy of the assets), never into the repository's assets."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ASSETS = REPO / "assets" / "mjcf"


def _twin(*args: str, extra: Path | None = None, env: dict[str, str] | None = None, timeout: float = 120.0):
    e = {**os.environ, **(env or {})}
    e.pop("TRAILER_TWIN_TRAILERS", None)
    if extra is not None:
        e["TRAILER_TWIN_TRAILERS"] = str(extra)
    return subprocess.run(
        [sys.executable, "-m", "twin", *args], capture_output=True, text=True, cwd=REPO, env=e, timeout=timeout
    )


@pytest.fixture
def my_cart(tmp_path: Path) -> Path:
    """``my_cart`` made from the luggage cart in a temporary trailer folder; returns that folder."""
    root = tmp_path / "trailers"
    root.mkdir()
    p = _twin("new-trailer", "my_cart", "--like", "luggage_cart", "--dir", str(root))
    assert p.returncode == 0, p.stderr
    assert f"export TRAILER_TWIN_TRAILERS={root}" in p.stdout  # outside the assets: says how it is found
    return root


def test_new_trailer_writes_the_folder_and_every_command_finds_it(my_cart: Path) -> None:
    import xml.etree.ElementTree as ET

    folder = my_cart / "my_cart"
    assert sorted(f.name for f in my_cart.iterdir()) == ["my_cart"]  # no staging folder left
    assert sorted(f.name for f in folder.iterdir()) == ["README.md", "my_cart.xml"]
    root = ET.parse(folder / "my_cart.xml").getroot()
    assert root.get("model") == "my_cart"
    assert "luggage_cart" not in (folder / "my_cart.xml").read_text().split("-->", 1)[1]  # names adapted
    readme = (folder / "README.md").read_text()
    assert readme.startswith("# my_cart — ")
    # every <numeric> of the MJCF has a row with its value and a source slot
    for el in root.iter("numeric"):
        assert f"| `{el.get('name')}` | {el.get('data')} | `<numeric>` | TODO: source |" in readme
    info = json.loads(_twin("info", "--trailer", "my_cart", extra=my_cart).stdout)
    assert f"| `l_hr` hitch -> footprint centre | {info['l_hr_m']:.6g} m |" in readme
    assert info["trailer"] == "my_cart" and info["rated_payload_kg"] == 250.0
    listed = _twin("list", "trailers", extra=my_cart).stdout
    assert any(line.startswith("my_cart ") for line in listed.splitlines())
    assert "my_cart" not in _twin("list", "trailers").stdout  # only where it is pointed at


def test_check_trailer_passes_a_new_trailer_without_the_course(my_cart: Path) -> None:
    p = _twin("check-trailer", "my_cart", "--no-course", extra=my_cart)
    assert p.returncode == 0, p.stdout + p.stderr
    assert p.stdout.splitlines() == [
        "check-trailer my_cart: PASS (geometry, hitch stop, static loads, short drive; not run: closed loop ci_short)"
    ]
    err = p.stderr.splitlines()
    assert err[0] == "check-trailer my_cart: [1/5] geometry ..." and "[5/5] closed loop ci_short: skipped" in err[-1]


def test_check_trailer_names_the_failed_check(my_cart: Path) -> None:
    xml = my_cart / "my_cart" / "my_cart.xml"
    xml.write_text(xml.read_text().replace('range="-1.3 1.3"', 'range="-1.3 1.1"'))
    p = _twin("check-trailer", "my_cart", "--no-course", extra=my_cart)
    assert p.returncode == 1
    (line,) = p.stdout.splitlines()
    assert line.startswith("check-trailer my_cart: FAIL: hitch stop: joint hitch_yaw: range -1.3 1.1 must be symmetric")


def test_a_broken_mjcf_is_named(my_cart: Path) -> None:
    """Not XML: the file and the parser's place, exit 2; XML MuJoCo refuses: FAIL: compile, nothing else run."""
    xml = my_cart / "my_cart" / "my_cart.xml"
    good = xml.read_text()
    xml.write_text(good.replace("<worldbody>", "<worldbody><oops", 1))
    p = _twin("check-trailer", "my_cart", "--no-course", extra=my_cart)
    assert p.returncode == 2 and p.stderr.strip().startswith(f"twin check-trailer: {xml}: not well-formed XML")
    xml.write_text(good.replace('size="0.075" contype="1"', 'size="abc" contype="1"', 1))
    p = _twin("check-trailer", "my_cart", "--no-course", extra=my_cart)
    assert p.returncode == 1
    assert p.stdout.startswith("check-trailer my_cart: FAIL: compile: ValueError: XML Error: bad format in attribute")
    assert "[1/5]" not in p.stderr


def test_check_trailer_fails_a_trailer_the_drive_cannot_tow() -> None:
    """The shipped storage box at its 60 kg rating: the drive stalls dragging it (README: stalls at 60 kg)."""
    p = _twin("check-trailer", "storage_box", "--no-course", "--quiet")
    assert p.returncode == 1 and p.stderr == ""
    assert p.stdout.startswith("check-trailer storage_box: FAIL: short drive: 60 kg: stalled at t = ")


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["new-trailer", "My-Cart"], "'My-Cart' is not a trailer name"),
        (["new-trailer", "2cart"], "'2cart' is not a trailer name"),
        (["new-trailer", "suitcase"], "trailer 'suitcase' exists"),
        (["new-trailer", "my_cart", "--like", "wheelbarrow"], "unknown template --like 'wheelbarrow'"),
        (["new-trailer", "my_cart", "--dir", "/nonexistent/trailers"], "not a folder"),
        (["check-trailer", "wheelbarrow"], "unknown trailer 'wheelbarrow'"),
        (["check-trailer", "suitcase", "--payload", "61"], "above the suitcase's rated payload"),
        (["render", "wheelbarrow", "--out", "x.png"], "unknown trailer 'wheelbarrow'"),
        (["render", "suitcase", "--out", "x.jpg"], "must end in .png"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(tmp_path: Path, args: list[str], says: str) -> None:
    root = tmp_path / "trailers"
    root.mkdir()
    args = [a if a != "x.png" and a != "x.jpg" else str(root / a) for a in args]
    if args[0] == "new-trailer" and "--dir" not in args:
        args += ["--dir", str(root)]
    before = sorted(ASSETS.iterdir())
    p = _twin(*args)
    assert p.returncode == 2, p.stdout + p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and says in p.stderr, p.stderr
    assert list(root.iterdir()) == [] and sorted(ASSETS.iterdir()) == before


def test_an_existing_folder_is_refused(my_cart: Path) -> None:
    p = _twin("new-trailer", "my_cart", "--dir", str(my_cart))  # found there only with the variable unset
    assert p.returncode == 2 and f"{my_cart / 'my_cart'} exists" in p.stderr


def test_new_trailer_writes_into_the_assets_by_default(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Without --dir the folder goes into the twin's assets (here a temporary copy of them)."""
    from twin import names as tn
    from twin import trailers
    from twin.newtrailer import new_trailer

    copy = tmp_path / "mjcf"
    shutil.copytree(ASSETS, copy)
    monkeypatch.setattr(tn, "ASSETS_DIR", copy)
    folder = new_trailer("yard_cart", "platform_trolley")
    assert folder == copy / "yard_cart" and (folder / "yard_cart.xml").is_file()
    assert "yard_cart" in trailers.discover([copy]) and not (ASSETS / "yard_cart").exists()


def test_render_draws_the_rig_headless(tmp_path: Path) -> None:
    """EGL (Mesa's or a GPU's) must work where the tests run: a missing headless GL fails here, with its reason."""
    from matplotlib.image import imread

    out = tmp_path / "cart.png"
    p = _twin("render", "luggage_cart", "--out", str(out), "--size", "640x400", env={"MUJOCO_GL": ""})
    assert p.returncode == 0, f"twin render failed (headless OpenGL missing?): {p.stderr.strip()}"
    assert p.stdout.strip() == f"twin render: wrote {out} (640x400)"
    img = imread(out)[..., :3]
    assert img.shape == (400, 640, 3)
    assert img.std() > 0.05 and img.mean() > 0.2  # lit: a floor, the rig, shading; not blank or black
    assert [f.name for f in tmp_path.iterdir()] == ["cart.png"]


def test_render_without_headless_gl_is_one_line(tmp_path: Path) -> None:
    """PyOpenGL already bound to another platform: EGL cannot be made, which must read as one line."""
    out = tmp_path / "cart.png"
    p = _twin("render", "luggage_cart", "--out", str(out), env={"MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "glx"})
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1 and "no headless OpenGL (egl:" in p.stderr, p.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_new_trailer_passes_check_trailer_with_the_closed_loop_course(my_cart: Path, tmp_path: Path) -> None:
    out = tmp_path / "course"
    p = _twin("check-trailer", "my_cart", "--out", str(out), extra=my_cart, timeout=600.0)
    assert p.returncode == 0, p.stdout + p.stderr[-3000:]
    assert p.stdout.strip() == (
        "check-trailer my_cart: PASS (geometry, hitch stop, static loads, short drive, closed loop ci_short)"
    )
    res = json.loads((out / "result.json").read_text())
    assert res["success"] and res["trailer"] == "my_cart"


def test_the_console_script_runs_the_twin_commands(capsys: pytest.CaptureFixture[str]) -> None:
    from trailer_twin.cli import main

    assert main(["twin", "new-trailer", "Bad-1"]) == 2
    assert "'Bad-1' is not a trailer name" in capsys.readouterr().err
    assert main(["twin", "check-trailer", "suitcase", "--no-course", "--quiet"]) == 0
    assert capsys.readouterr().out.startswith("check-trailer suitcase: PASS (")
