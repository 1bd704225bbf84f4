"""Where the shipped model is, without importing torch (``nav run`` says what it does before the
few seconds that loading torch and the model take)."""

from __future__ import annotations

from pathlib import Path

from ttutil.resources import data_dir


def shipped_model_dir() -> Path:
    """The nominal model that ships with the project (``models/nominal/`` in a checkout, package data
    ``training/nominal_model`` in an installed wheel): the default model of ``nav run`` and the benches."""
    return data_dir("training", "nominal_model", "models/nominal", "model.json")
