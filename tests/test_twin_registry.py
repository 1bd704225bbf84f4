"""twin.registry: name -> default config -> object, for trailers and the shipped scenarios."""

from __future__ import annotations

import pytest

import twin
from twin.config import TwinConfig
from twin.errors import TwinConfigError
from twin.registry import SCENARIOS, TRAILERS
from twin.scenario import Scenario, ScenarioError


def test_trailer_registry_names_are_twin_trailers():
    assert tuple(TRAILERS) == twin.TRAILERS and "suitcase" in TRAILERS
    assert TRAILERS["suitcase"].name == "suitcase.xml"


def test_trailer_config_and_overrides():
    assert TRAILERS.config("suitcase") == TwinConfig(trailer="suitcase")
    cfg = TRAILERS.config("suitcase", payload_kg=20.0, lidar=False)
    assert cfg.payload_kg == 20.0 and cfg.lidar is False and cfg.trailer == "suitcase"
    with pytest.raises(TwinConfigError, match="^unknown trailer 'pram'; valid: .*suitcase"):
        TRAILERS.config("pram")
    with pytest.raises(TwinConfigError, match="^TwinConfig has no field 'payload'"):
        TRAILERS.config("suitcase", payload=3.0)
    with pytest.raises(TwinConfigError, match=r"payload_kg = 500.0 is outside \[0, 300\] kg"):
        TRAILERS.config("suitcase", payload_kg=500.0)


def test_scenario_registry():
    assert {"demo", "ci_short"} <= set(SCENARIOS)
    sc = SCENARIOS.config("ci_short")
    assert isinstance(sc, Scenario) and sc.source == str(SCENARIOS["ci_short"])
    heavier = SCENARIOS.config("ci_short", payload_kg=sc.payload_kg + 1.0)
    assert heavier.payload_kg == sc.payload_kg + 1.0 and heavier.overrides == {"payload_kg": sc.payload_kg + 1.0}
    with pytest.raises(TwinConfigError, match="^unknown scenario 'nope'; valid: .*demo"):
        SCENARIOS.config("nope")
    with pytest.raises(ScenarioError, match="above the .* rated payload"):
        SCENARIOS.config("ci_short", payload_kg=299.0)


def test_load_builds_a_twin():
    tw = twin.load("suitcase", lidar=False)
    assert tw.cfg.trailer == "suitcase" and tw.cfg.lidar is False
