"""Nominal-model checkpoints: a small folder that loads without the training code path.

```
DIR/model.json    format, architecture (n_f, dt_s, wheelbase_m, hidden, ...), normalisation,
                  the weights file's sha256, and (when trained) training config, dataset, metrics
DIR/weights.npz   float64 arrays layer{i}_W (out, in), layer{i}_b (out,)
DIR/metrics.json  the metrics block again, for tools that only want numbers (optional)
```

:func:`save_nominal` writes atomically (a temporary folder renamed into place). :func:`load_nominal`
validates everything and raises :class:`CheckpointError` with one line naming the folder, the
file and the problem.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from training.features import FRAME_FEATURES, FRAME_UNITS
from training.model import NominalModel
from twin.paper import PAPER_HORIZON

FORMAT = "trailer-twin-nominal"
FORMAT_VERSION = 1
MODEL_JSON = "model.json"
WEIGHTS_NPZ = "weights.npz"
METRICS_JSON = "metrics.json"


class CheckpointError(ValueError):
    """A checkpoint folder is missing, corrupt or of another format. The message is one line."""


def _sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, (tuple, set)):
        return list(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")


def _weights_bytes(model: NominalModel) -> tuple[bytes, list[str]]:
    arrays: dict[str, np.ndarray] = {}
    for i, (w, b) in enumerate(model.mlp.numpy_layers()):
        arrays[f"layer{i}_W"] = w
        arrays[f"layer{i}_b"] = b
    buf = io.BytesIO()
    # numpy's stub types **kwds against savez's allow_pickle keyword; the keys here are layerN_W/b
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue(), list(arrays)


def checkpoint_document(model: NominalModel, info: dict[str, Any] | None = None) -> dict[str, Any]:
    """The ``model.json`` content for ``model`` (without the weights hash)."""
    p = model.numpy_params()
    doc: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "spec": model.spec(),
        "normalisation": {
            "frame_features": list(FRAME_FEATURES),
            "frame_units": list(FRAME_UNITS),
            "frame_mean": p["z_mean"][: len(FRAME_FEATURES)].tolist(),
            "frame_std": p["z_std"][: len(FRAME_FEATURES)].tolist(),
            "out_mean": p["out_mean"],
            "out_std": p["out_std"],
        },
        "z_layout": "z_k = [theta, omega_zeta, v, delta] x (n_f + 1) frames, oldest first",
    }
    for key, val in (info or {}).items():
        if key in doc:
            raise ValueError(f"info key '{key}' clashes with a checkpoint field")
        doc[key] = val
    return doc


def save_nominal(model: NominalModel, out_dir: str | os.PathLike, info: dict[str, Any] | None = None) -> Path:
    """Write ``model`` (+ optional ``info`` blocks: ``training``, ``dataset``, ``metrics``) to ``out_dir``.

    Atomic: the folder appears complete or not at all. An existing folder is replaced only if it
    is empty or a checkpoint (has ``model.json``); anything else is refused.
    """
    out = Path(out_dir)
    if out.exists():
        if not out.is_dir():
            raise CheckpointError(f"{out}: exists and is not a folder; not overwritten")
        if any(out.iterdir()) and not (out / MODEL_JSON).is_file():
            raise CheckpointError(f"{out}: folder is not empty and not a checkpoint; not overwritten")
    out.parent.mkdir(parents=True, exist_ok=True)
    blob, names = _weights_bytes(model)
    doc = checkpoint_document(model, info)
    doc["weights"] = {"file": WEIGHTS_NPZ, "sha256": _sha256_bytes(blob), "arrays": names}
    text = json.dumps(doc, indent=2, sort_keys=False, default=_json_default, allow_nan=False)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp"))
    old: Path | None = None
    try:
        (tmp / WEIGHTS_NPZ).write_bytes(blob)
        (tmp / MODEL_JSON).write_text(text + "\n")
        if "metrics" in doc:
            (tmp / METRICS_JSON).write_text(
                json.dumps(doc["metrics"], indent=2, default=_json_default, allow_nan=False) + "\n"
            )
        os.chmod(tmp, 0o755)
        old = None
        if out.exists():
            old = out.parent / f".{out.name}.old.{os.getpid()}"
            os.replace(out, old)
        os.replace(tmp, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and old.exists() and not out.exists():
            os.replace(old, out)  # interrupted between the two renames: the earlier checkpoint stays
        raise
    return out


def read_checkpoint_info(path: str | os.PathLike) -> dict[str, Any]:
    """The validated ``model.json`` document of a checkpoint folder."""
    d = Path(path)
    where = str(d)
    if not d.is_dir():
        raise CheckpointError(f"{where}: no such checkpoint folder")
    mj = d / MODEL_JSON
    if not mj.is_file():
        raise CheckpointError(f"{where}: missing {MODEL_JSON} (not a nominal-model checkpoint)")
    try:
        doc = json.loads(mj.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{where}/{MODEL_JSON}: not valid JSON ({str(exc).splitlines()[0]})") from None
    if not isinstance(doc, dict):
        raise CheckpointError(f"{where}/{MODEL_JSON}: expected a JSON object")
    if doc.get("format") != FORMAT:
        raise CheckpointError(f"{where}/{MODEL_JSON}: format is {doc.get('format')!r}, expected {FORMAT!r}")
    if doc.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{where}/{MODEL_JSON}: format_version {doc.get('format_version')!r} is not supported "
            f"(this loader reads {FORMAT_VERSION})"
        )
    for key in ("spec", "normalisation", "weights"):
        if not isinstance(doc.get(key), dict):
            raise CheckpointError(f"{where}/{MODEL_JSON}: missing or invalid '{key}' block")
    return doc


def _num(where: str, block: dict, key: str, positive: bool = False) -> float:
    val = block.get(key)
    if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(float(val)):
        raise CheckpointError(f"{where}: '{key}' must be a finite number, got {val!r}")
    if positive and not float(val) > 0.0:
        raise CheckpointError(f"{where}: '{key}' must be positive, got {val!r}")
    return float(val)


def load_nominal(path: str | os.PathLike, dtype: torch.dtype = torch.float64) -> NominalModel:
    """Load a checkpoint folder into a :class:`NominalModel` (eval mode, no gradients needed)."""
    d = Path(path)
    doc = read_checkpoint_info(d)
    where = f"{d}/{MODEL_JSON}"
    spec, norm, wblk = doc["spec"], doc["normalisation"], doc["weights"]
    try:
        n_f = int(spec["n_f"])
        hidden = [int(h) for h in spec["hidden"]]
        predict_increment = bool(spec.get("predict_increment", False))
        horizon = int(spec.get("horizon", PAPER_HORIZON.N))
    except (KeyError, TypeError, ValueError, OverflowError):
        raise CheckpointError(f"{where}: 'spec' needs integer n_f and a list 'hidden'") from None
    # plausibility (a corrupt spec must not allocate a network of 1e30 units): the paper's model is
    # n_f = 3, hidden (64, 32, 16), N = 30
    if not (0 <= n_f <= 50 and 1 <= len(hidden) <= 16 and all(1 <= h <= 4096 for h in hidden) and 1 <= horizon <= 1000):
        raise CheckpointError(
            f"{where}: 'spec' out of range (n_f {n_f} in [0, 50], hidden {hidden} of 1..16 "
            f"layers of 1..4096, horizon {horizon} in [1, 1000])"
        )
    if spec.get("activation", "tanh") != "tanh":
        raise CheckpointError(f"{where}: activation {spec.get('activation')!r} is not supported")
    dt_s = _num(where, spec, "dt_s", positive=True)
    wheelbase_m = _num(where, spec, "wheelbase_m", positive=True)
    if list(norm.get("frame_features", [])) != list(FRAME_FEATURES):
        raise CheckpointError(
            f"{where}: frame_features {norm.get('frame_features')!r}, expected {list(FRAME_FEATURES)}"
        )
    try:
        fm = np.asarray(norm["frame_mean"], dtype=np.float64)
        fs = np.asarray(norm["frame_std"], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        raise CheckpointError(f"{where}: normalisation needs numeric frame_mean/frame_std") from None
    if (
        fm.shape != (len(FRAME_FEATURES),)
        or fs.shape != fm.shape
        or not np.all(np.isfinite(fm))
        or not np.all(np.isfinite(fs))
        or np.any(fs <= 0.0)
    ):
        raise CheckpointError(f"{where}: normalisation frame_mean/frame_std must be 4 finite numbers, std > 0")
    out_mean = _num(where, norm, "out_mean")
    out_std = _num(where, norm, "out_std", positive=True)

    wfile = d / str(wblk.get("file", WEIGHTS_NPZ))
    if not wfile.is_file():
        raise CheckpointError(f"{d}: missing weights file {wfile.name}")
    blob = wfile.read_bytes()
    if _sha256_bytes(blob) != wblk.get("sha256"):
        raise CheckpointError(f"{wfile}: sha256 does not match {MODEL_JSON} (corrupt or edited weights)")
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
            arrays = {k: np.asarray(npz[k], dtype=np.float64) for k in npz.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise CheckpointError(f"{wfile}: not a readable npz ({str(exc).splitlines()[0]})") from None

    try:
        model = NominalModel(
            n_f=n_f,
            dt_s=dt_s,
            wheelbase_m=wheelbase_m,
            hidden=hidden,
            predict_increment=predict_increment,
            frame_mean=fm,
            frame_std=fs,
            out_mean=out_mean,
            out_std=out_std,
            horizon=horizon,
            dtype=dtype,
        )
    except ValueError as exc:
        raise CheckpointError(f"{where}: invalid spec ({exc})") from None
    with torch.no_grad():
        for i, layer in enumerate(model.mlp.linears):
            for key, param in ((f"layer{i}_W", layer.weight), (f"layer{i}_b", layer.bias)):
                if key not in arrays:
                    raise CheckpointError(f"{wfile}: missing array '{key}'")
                a = arrays[key]
                if tuple(a.shape) != tuple(param.shape):
                    raise CheckpointError(f"{wfile}: array '{key}' has shape {a.shape}, expected {tuple(param.shape)}")
                if not np.all(np.isfinite(a)):
                    raise CheckpointError(f"{wfile}: array '{key}' contains non-finite values")
                param.copy_(torch.from_numpy(a).to(dtype))
    extra = set(arrays) - {f"layer{i}_{s}" for i in range(len(model.mlp.layers)) for s in "Wb"}
    if extra:
        raise CheckpointError(f"{wfile}: unexpected arrays {sorted(extra)} for hidden {hidden}")
    model.eval()
    model.requires_grad_(False)
    return model
