"""Each trailer's rated payload: one number in its MJCF (``<numeric name="rated_payload_kg">``), read by
``twin.trailers.rated_payload_kg`` and enforced by the twin's config and the dataset generator."""

from __future__ import annotations

import pytest

import twin.trailers
from twin import TRAILERS
from twin import names as tn
from twin.config import PAYLOAD_MAX_KG, TwinConfig
from twin.errors import TwinConfigError
from twin.trailers import rated_payload_kg


@pytest.mark.parametrize("trailer", TRAILERS)
def test_every_trailer_states_a_rating_and_the_compiled_model_carries_it(trailer):
    from twin.compose import compile_model

    rated = rated_payload_kg(trailer)
    assert 0.0 < rated <= PAYLOAD_MAX_KG
    m, _ = compile_model(TwinConfig(trailer=trailer, lidar=False))
    assert tn.numeric(m, tn.TRAILER + tn.RATED_PAYLOAD) == rated  # the file read and the model agree


@pytest.mark.parametrize("trailer", TRAILERS)
def test_the_rating_is_the_twins_limit(trailer):
    rated = rated_payload_kg(trailer)
    assert TwinConfig(trailer=trailer, payload_kg=rated, lidar=False).payload_kg == rated
    with pytest.raises(TwinConfigError) as ei:
        TwinConfig(trailer=trailer, payload_kg=rated + 0.5, lidar=False)
    assert str(ei.value) == (
        f"payload_kg {rated + 0.5:g} kg is above the {trailer}'s rated payload {rated:g} kg "
        "(rated_payload_kg in its MJCF)"
    )


def test_a_trailer_file_without_a_rating_is_an_error(tmp_path, monkeypatch):
    xml = tmp_path / "bare" / "bare.xml"
    xml.parent.mkdir()
    xml.write_text('<mujoco model="bare"><custom><numeric name="other" data="1"/></custom></mujoco>')
    monkeypatch.setattr(twin.trailers, "ASSETS_DIR", tmp_path)
    with pytest.raises(KeyError, match="rated_payload_kg"):
        rated_payload_kg.__wrapped__("bare")


def test_datagen_refuses_a_payload_above_a_listed_trailers_rating():
    from datagen.config import DatagenConfig, DatagenConfigError

    rated = rated_payload_kg("storage_box")
    DatagenConfig(trailers=("platform_trolley",), payloads_kg=(rated + 10.0,))  # the trolley carries it
    with pytest.raises(DatagenConfigError, match=f"above the storage_box's rated payload {rated:g} kg"):
        DatagenConfig(trailers=("platform_trolley", "storage_box"), payloads_kg=(5.0, rated + 10.0))


def test_twin_info_reports_the_rating(capsys):
    from twin.__main__ import main

    assert main(["info", "--trailer", "luggage_cart"]) == 0
    import json

    assert json.loads(capsys.readouterr().out)["rated_payload_kg"] == rated_payload_kg("luggage_cart")
