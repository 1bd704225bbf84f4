"""``trailer-twin list trailers|terrains|scenarios|conditions`` (one line each, described where the thing
is described) and ``--help`` that shows every default and choice (``ttutil.helpfmt``)."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from twin import TERRAINS, TRAILERS

REPO = Path(__file__).resolve().parents[1]


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", *args], capture_output=True, text=True, cwd=REPO, timeout=120, check=False
    )


def _rows(out: str) -> dict[str, str]:
    return {line.split()[0]: line for line in out.splitlines() if line.strip()}


def test_list_trailers_shows_each_readme_title_and_mjcf_rating():
    from twin.names import ASSETS_DIR
    from twin.trailers import rated_payload_kg

    r = _cli("trailer_twin", "list", "trailers")
    assert r.returncode == 0 and r.stderr == "", r.stderr
    rows = _rows(r.stdout)
    assert list(rows) == list(TRAILERS)
    for t in TRAILERS:
        title = (ASSETS_DIR / t / "README.md").read_text().splitlines()[0].split(" — ", 1)[1]
        assert rows[t].endswith(title) and f"rated {rated_payload_kg(t):g} kg" in rows[t], rows[t]


def test_list_scenarios_covers_every_shipped_file_with_its_description():
    from twin.scenario import load_scenario, shipped_scenarios_dir

    r = _cli("trailer_twin", "list", "scenarios")
    assert r.returncode == 0, r.stderr
    rows = _rows(r.stdout)
    files = sorted(shipped_scenarios_dir().glob("*.toml"))
    assert list(rows) == [f.stem for f in files]
    for f in files:
        sc = load_scenario(f)
        assert sc.description, f"{f.name}: no description (the list shows it)"
        assert rows[f.stem].endswith(sc.description) and f"{sc.trailer}, {sc.payload_kg:g} kg" in rows[f.stem]


def test_list_conditions_and_terrains():
    from experiments.config import CONDITIONS

    rows = _rows(_cli("trailer_twin", "list", "conditions").stdout)
    assert list(rows) == [c.name for c in CONDITIONS]
    for c in CONDITIONS:
        assert c.label in rows[c.name] and ("in training" in rows[c.name]) == c.trained
    r = _cli("twin", "list", "terrains")
    assert r.returncode == 0
    rows = _rows(r.stdout)
    assert list(rows) == list(TERRAINS) and not any("not described" in v for v in rows.values())


def test_twin_list_matches_trailer_twin_list():
    assert _cli("twin", "list", "trailers").stdout == _cli("trailer_twin", "list", "trailers").stdout


@pytest.mark.parametrize("args, needle", [([], "say what to list"), (["bogus"], "unknown list 'bogus'")])
def test_bad_list_is_one_line(args, needle):
    r = _cli("trailer_twin", "list", *args)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and needle in r.stderr and "trailers, terrains, scenarios, conditions" in r.stderr


def _parsers() -> dict[str, argparse.ArgumentParser]:
    import benchmarks.__main__ as bench
    import datagen.cli as datagen_cli
    import datagen.mcap_import as mcap_import
    import experiments.__main__ as experiments
    import nav.__main__ as nav
    import training.__main__ as training
    import twin.__main__ as twin_main

    return {
        "nav": nav._parser(),
        "twin": twin_main._parser(),
        "datagen": datagen_cli.build_parser(),
        "import-mcap": mcap_import.build_parser(),
        "experiments": experiments.build_parser(),
        "benchmarks": bench.build_parser(),
        "train": training._train_parser(),
        "train eval": training._eval_parser(),
    }


def test_every_documented_help_shows_its_defaults_and_choices():
    from ttutil.helpfmt import undocumented_defaults

    bad = [line for p in _parsers().values() for line in undocumented_defaults(p)]
    assert bad == []


def test_the_help_check_catches_a_hidden_default():
    from ttutil.helpfmt import undocumented_defaults

    plain = argparse.ArgumentParser(prog="x")
    plain.add_argument("--seed", type=int, default=3, help="the seed")
    plain.add_argument("--kind", choices=("a", "b"), metavar="K", help="a kind")
    assert undocumented_defaults(plain) == ["x --seed: default not shown", "x --kind: choices hidden by metavar 'K'"]


def test_datagen_help_lists_trailers_terrains_and_defaults():
    r = _cli("datagen", "--help")
    text = " ".join(r.stdout.split())
    assert r.returncode == 0
    for name in (*TRAILERS, *TERRAINS):
        assert name in text
    assert "(default: 40)" in text and "(default: 1500)" in text and "(default: 0,5,10,15,20)" in text
