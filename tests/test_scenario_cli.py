"""``python -m nav``: bad input is one clear line and a non-zero exit, nothing written."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from nav.__main__ import EXIT_BAD_INPUT, main

REPO = Path(__file__).resolve().parents[1]


def _err_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    return err


def test_missing_scenario_file(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(tmp_path / "nope.toml"), "--out", str(out)]) == EXIT_BAD_INPUT
    assert "nope.toml: no such file" in _err_line(capsys)
    assert not out.exists()


def test_unknown_trailer_names_the_field(tmp_path, capsys):
    sc = tmp_path / "bad.toml"
    sc.write_text('trailer = "pram"\nstart = {x = 0.0, y = 0.0}\ngoal = {x = 5.0, y = 0.0}\n')
    out = tmp_path / "out"
    assert main(["run", str(sc), "--out", str(out)]) == EXIT_BAD_INPUT
    line = _err_line(capsys)
    assert "bad.toml: trailer: unknown trailer 'pram'" in line and "platform_trolley" in line
    assert not out.exists()


def test_start_inside_obstacle_refused(tmp_path, capsys):
    sc = tmp_path / "inside.toml"
    sc.write_text(
        'trailer = "suitcase"\nstart = {x = 0.0, y = 0.0}\ngoal = {x = 5.0, y = 0.0}\n'
        "[[obstacles]]\nx = 0.2\ny = 0.0\nr = 0.3\n"
    )
    assert main(["run", str(sc), "--out", str(tmp_path / "out")]) == EXIT_BAD_INPUT
    assert "inside.toml: start: " in _err_line(capsys)


def test_bad_model_folder(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["run", str(REPO / "scenarios" / "demo.toml"), "--out", str(out), "--model", str(tmp_path / "no_model")])
    assert rc == EXIT_BAD_INPUT
    assert "no_model" in _err_line(capsys)
    assert not out.exists()


def test_bad_option_value_is_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as ei:
        main(["run", str(REPO / "scenarios" / "demo.toml"), "--out", str(tmp_path), "--residual", "maybe"])
    assert ei.value.code == EXIT_BAD_INPUT
    assert "--residual" in _err_line(capsys)


def test_module_entry_point_exits_non_zero():
    proc = subprocess.run(
        [sys.executable, "-m", "nav", "run", "missing.toml", "--out", "x"],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=120,
    )
    assert proc.returncode == EXIT_BAD_INPUT
    assert proc.stderr.strip() == "nav: missing.toml: no such file"


# ------------------------------------------------------------------ --trailer / --payload / --payload-position


@pytest.mark.parametrize(
    "flags, needle",
    [
        (["--trailer", "pram"], "nav: argument --trailer: invalid choice: 'pram'"),
        (["--payload", "-3"], "nav: --payload: must be a finite number >= 0 (kg), got -3"),
        (["--payload", "nan"], "nav: --payload: must be a finite number >= 0 (kg), got nan"),
        (["--trailer", "suitcase", "--payload", "80"], "above the suitcase's rated payload 60 kg"),
        (["--payload-position", "1,2"], "nav: argument --payload-position: expected X,Y,Z"),
        (["--payload-position", "2,0,0"], "nav: --payload-position 2,0,0: "),
    ],
)
def test_bad_override_is_one_line_and_writes_nothing(tmp_path, flags, needle):
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "nav", "run", "demo", "--out", str(out), *flags],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert proc.returncode == EXIT_BAD_INPUT, proc.stderr
    err = proc.stderr.strip()
    assert err.count("\n") == 0 and needle in err, err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_a_longer_trailer_is_checked_against_the_start(tmp_path, capsys):
    """The footprint check runs for the trailer the run will tow, not the file's."""
    sc = tmp_path / "tight.toml"
    sc.write_text(
        'trailer = "suitcase"\nstart = {x = 0.0, y = 0.0}\ngoal = {x = 6.0, y = 0.0}\n'
        "[[obstacles]]\nx = -1.6\ny = 0.0\nr = 0.2\n"
    )
    from nav.scenario import load_scenario

    load_scenario(sc)  # the file's own trailer clears the post
    out = tmp_path / "out"
    assert main(["run", str(sc), "--out", str(out), "--trailer", "luggage_cart"]) == EXIT_BAD_INPUT
    line = _err_line(capsys)
    assert line.startswith("nav: --trailer luggage_cart: ") and "start: the vehicle/trailer footprint overlaps" in line
    assert not out.exists()


def test_overrides_reach_the_run_and_config_json(tmp_path, monkeypatch, capsys):
    """What the run is handed, and config.json's scenario record, carry the command line's values."""
    import json

    import nav.loop as loop_mod
    from nav.config import resolve_config

    seen = []

    def fake_run(sc, out, model_dir, **kw):
        assert kw["summary"] is True  # nav run draws summary.png
        seen.append(sc)
        out.mkdir(parents=True)
        (out / "config.json").write_text(resolve_config(sc, model_dir).to_json())
        raise RuntimeError("stop here")

    monkeypatch.setattr(loop_mod, "run_scenario", fake_run)
    out = tmp_path / "out"
    argv = ["run", "demo", "--out", str(out), "--trailer", "luggage_cart", "--payload", "40"]
    rc = main([*argv, "--payload-position", "0.1,-0.1,0.05", "--quiet"])
    assert rc == 1 and "stop here" in capsys.readouterr().err
    (sc,) = seen
    assert (sc.trailer, sc.payload_kg, sc.payload_position_m) == ("luggage_cart", 40.0, (0.1, -0.1, 0.05))
    assert sc.twin_config().payload_position_m == (0.1, -0.1, 0.05)
    rec = json.loads((out / "config.json").read_text())["scenario"]
    assert (rec["trailer"], rec["payload_kg"], rec["payload_position_m"]) == ("luggage_cart", 40.0, [0.1, -0.1, 0.05])
    assert rec["overrides"] == {"trailer": "luggage_cart", "payload_kg": 40.0, "payload_position_m": [0.1, -0.1, 0.05]}
    assert rec["name"] == "demo"  # the rest is the file's
