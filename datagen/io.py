"""HDF5 dataset I/O, schema version 1 (docs/architecture.md, "Dataset").

```
/                         attrs: schema_version=1, dt_s, generator, config (JSON)
/trajectories/<id>/       attrs: trailer, payload_kg, friction, terrain, seed,
                                 wheelbase_m, l_fh_m, l_hr_m   (+ any extra randomisation attrs)
    t            (T,)   float64  s
    state        (T,5)  float64  measured  x_f,y_f,psi,zeta,omega_zeta  (attrs names, units)
    state_true   (T,5)  float64  ground truth, same columns
    input        (T,2)  float64  command v,delta held over [t_k, t_k+dt)
    input_meas   (T,2)  float64  measured v,delta
```

Writes are atomic: everything goes to a hidden temporary file in the destination folder
(``.<name>.<random>.tmp``), which is renamed onto the destination only once it is complete, so an
interrupted write never leaves a file that looks whole. Reads validate every field and raise
:class:`DatasetError` with one line naming the file, the group and the field.

Extra root and trajectory attributes may be ``str``, ``int``, ``float``, ``bool`` or JSON-able ``dict``/
``list`` values; the latter are stored as JSON strings and their names listed in the
``json_attrs`` attribute of the same object, so they come back as the same Python objects.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from ttutil.atomic import temp_path_beside
from ttutil.outpath import OutputPathError, check_output_file, replace_into_place
from twin.config import FRICTION_MAX, check_payload_kg
from twin.errors import TwinConfigError
from twin.state import INPUT_NAMES, INPUT_UNITS, STATE_NAMES, STATE_UNITS

SCHEMA_VERSION = 1
GENERATOR = "trailer-twin datagen"
TRAJ_GROUP = "trajectories"

# field -> (trailing shape, names, units); the leading dimension is T, shared by all fields.
FIELDS: dict[str, tuple[tuple[int, ...], tuple[str, ...], tuple[str, ...]]] = {
    "t": ((), ("t",), ("s",)),
    "state": ((len(STATE_NAMES),), STATE_NAMES, STATE_UNITS),
    "state_true": ((len(STATE_NAMES),), STATE_NAMES, STATE_UNITS),
    "input": ((len(INPUT_NAMES),), INPUT_NAMES, INPUT_UNITS),
    "input_meas": ((len(INPUT_NAMES),), INPUT_NAMES, INPUT_UNITS),
}

# Plausibility bounds the reader and the writer enforce (a file is refused with one line, never
# read into an RMSE of inf): every array value within +-FIELD_ABS_MAX (1000 km, 1e6 rad = 160 000
# unwrapped turns, 1e6 s = 11 days; a square of 1e300 overflows to inf); payload and friction
# within the twin's bounds (twin.config); the geometry lengths positive and below GEOMETRY_MAX_M.
FIELD_ABS_MAX = 1.0e6
GEOMETRY_MAX_M = 10.0


# required trajectory attributes -> the Python type they convert to (TrajectoryMeta's first fields)
REQUIRED_TRAJ_ATTRS: dict[str, type] = {
    "trailer": str,
    "payload_kg": float,
    "friction": float,
    "terrain": str,
    "seed": int,
    "wheelbase_m": float,
    "l_fh_m": float,
    "l_hr_m": float,
}


@dataclass(frozen=True)
class TrajectoryMeta:
    """What one trajectory was run with: the attributes every schema-v1 trajectory carries (its HDF5
    group's attrs, in this order), typed, and the plate stack's position where the file records it
    (datagen does, a bag does not). Other attributes (randomisation, provenance) stay in
    :attr:`Trajectory.attrs` as they are."""

    trailer: str
    payload_kg: float
    friction: float
    terrain: str
    seed: int
    wheelbase_m: float
    l_fh_m: float
    l_hr_m: float
    # TwinConfig.payload_position_m: x, y from the trailer's payload mount, z above it (m); None: not recorded
    payload_position_m: tuple[float, float, float] | None = None

    @classmethod
    def from_attrs(cls, attrs: Mapping[str, Any], where: str = "trajectory") -> TrajectoryMeta:
        """The record from a trajectory's attributes: every required field present, of its type and
        within its range (payload and friction: the twin's own checks). DatasetError (one line) otherwise."""
        vals: dict[str, Any] = {}
        for key, typ in REQUIRED_TRAJ_ATTRS.items():
            if key not in attrs:
                raise _fail(where, f"missing attribute '{key}'")
            vals[key] = _typed_attr(where, key, attrs[key], typ)
        try:
            check_payload_kg(vals["payload_kg"])
        except TwinConfigError as exc:
            raise _fail(where, f"attribute {exc}") from None
        for key, lo, lo_open, hi in _ATTR_RANGES:
            v = vals[key]
            if not ((v > lo if lo_open else v >= lo) and v <= hi):
                raise _fail(where, f"attribute '{key}' = {v:g} is outside {'(' if lo_open else '['}{lo:g}, {hi:g}]")
        pos = attrs.get("payload_position_m")
        if pos is not None:
            if not isinstance(pos, (list, tuple, np.ndarray)) or len(pos) != 3:
                raise _fail(where, f"attribute 'payload_position_m' must be [x, y, z] (m), got {pos!r}")
            vals["payload_position_m"] = tuple(_typed_attr(where, "payload_position_m", v, float) for v in pos)
        return cls(**vals)

    def to_attrs(self) -> dict[str, Any]:
        """The attributes, by name (the order of the fields; the position as a list, absent when None)."""
        out = dataclasses.asdict(self)
        pos = out.pop("payload_position_m")
        if pos is not None:
            out["payload_position_m"] = list(pos)
        return out


# the attributes whose range the dataset checks itself: (key, lo, lo exclusive, hi)
_ATTR_RANGES: tuple[tuple[str, float, bool, float], ...] = (
    ("friction", 0.0, True, FRICTION_MAX),
    ("wheelbase_m", 0.0, True, GEOMETRY_MAX_M),
    ("l_fh_m", 0.0, False, GEOMETRY_MAX_M),
    ("l_hr_m", 0.0, True, GEOMETRY_MAX_M),
)
_JSON_ATTRS_KEY = "json_attrs"
_ROOT_RESERVED = ("schema_version", "dt_s", "generator", "config", "n_trajectories", _JSON_ATTRS_KEY)


class DatasetError(ValueError):
    """A dataset file or object does not follow schema v1. The message is one line."""


@dataclass
class Trajectory:
    """One rollout: ``T`` control ticks at ``dt_s`` (arrays in SI units, columns per twin.state)."""

    id: str
    t: np.ndarray  # (T,) s
    state: np.ndarray  # (T, 5) measured
    state_true: np.ndarray  # (T, 5) ground truth
    input: np.ndarray  # (T, 2) command held over [t_k, t_k + dt)
    input_meas: np.ndarray  # (T, 2) measured
    attrs: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(np.shape(self.t)[0])

    @property
    def n_steps(self) -> int:
        return len(self)

    @property
    def meta(self) -> TrajectoryMeta:
        """The typed record of the required attributes (DatasetError when they do not follow schema v1)."""
        return TrajectoryMeta.from_attrs(self.attrs, f"trajectory '{self.id}'")


@dataclass
class Dataset:
    """A set of trajectories sharing one control period ``dt_s`` and the config that made them."""

    dt_s: float
    config: dict[str, Any]
    trajectories: list[Trajectory]
    generator: str = GENERATOR
    schema_version: int = SCHEMA_VERSION
    attrs: dict[str, Any] = field(default_factory=dict)  # extra root attrs (e.g. events, coverage)

    def __len__(self) -> int:
        return len(self.trajectories)

    def __iter__(self) -> Iterator[Trajectory]:
        return iter(self.trajectories)

    def ids(self) -> list[str]:
        return [tr.id for tr in self.trajectories]

    def get(self, traj_id: str) -> Trajectory:
        for tr in self.trajectories:
            if tr.id == traj_id:
                return tr
        raise KeyError(traj_id)

    def iter_trajectories(self, **match: Any) -> Iterator[Trajectory]:
        """Trajectories whose attributes equal every keyword, e.g. ``trailer="flight_case"``."""
        for tr in self.trajectories:
            if all(tr.attrs.get(k) == v for k, v in match.items()):
                yield tr

    @property
    def n_steps_total(self) -> int:
        return sum(len(tr) for tr in self.trajectories)


# --------------------------------------------------------------------------------------------
# validation shared by the writer (in-memory objects) and the reader (file contents)


def _fail(where: str, what: str) -> DatasetError:
    return DatasetError(f"{where}: {what}")


def _check_array(where: str, name: str, arr: Any, n_rows: int | None) -> np.ndarray:
    trailing, _, _ = FIELDS[name]
    a = np.asarray(arr)
    if a.dtype != np.float64:
        raise _fail(where, f"field '{name}' has dtype {a.dtype}, expected float64")
    if a.ndim != 1 + len(trailing) or tuple(a.shape[1:]) != trailing:
        want = "(T," + ",".join(str(d) for d in trailing) + ")"
        raise _fail(where, f"field '{name}' has shape {a.shape}, expected {want}")
    if n_rows is not None and a.shape[0] != n_rows:
        raise _fail(where, f"field '{name}' has {a.shape[0]} rows, 't' has {n_rows}")
    if not np.all(np.isfinite(a)):
        raise _fail(where, f"field '{name}' contains non-finite values")
    if a.size and float(np.max(np.abs(a))) > FIELD_ABS_MAX:
        raise _fail(
            where,
            f"field '{name}' has a value of magnitude {float(np.max(np.abs(a))):.3g}, beyond the "
            f"plausible {FIELD_ABS_MAX:g} (datagen.io.FIELD_ABS_MAX)",
        )
    return a


def _typed_attr(where: str, key: str, val: Any, typ: type) -> Any:
    """``val`` as ``typ`` (str, int or float), or DatasetError (one line)."""
    if typ is str:
        if not isinstance(val, str):
            raise _fail(where, f"attribute '{key}' must be a string, got {type(val).__name__}")
        return val
    if typ is int:
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)):
            raise _fail(where, f"attribute '{key}' must be an integer, got {type(val).__name__}")
        return int(val)
    if isinstance(val, bool) or not isinstance(val, (int, float, np.integer, np.floating)):
        raise _fail(where, f"attribute '{key}' must be a number, got {type(val).__name__}")
    if not math.isfinite(float(val)):
        raise _fail(where, f"attribute '{key}' is not finite")
    return float(val)


def _check_traj_attrs(where: str, attrs: Mapping[str, Any]) -> dict[str, Any]:
    """The attributes with the required ones checked and converted (:class:`TrajectoryMeta`)."""
    meta = TrajectoryMeta.from_attrs(attrs, where).to_attrs()
    return {**attrs, **{k: meta[k] for k in REQUIRED_TRAJ_ATTRS}}


def validate_trajectory(traj: Trajectory, where: str = "trajectory") -> None:
    """Raise :class:`DatasetError` if ``traj`` does not follow schema v1."""
    where = f"{where} '{traj.id}'"
    if not isinstance(traj.id, str) or not traj.id or "/" in traj.id:
        raise _fail(where, "id must be a non-empty string without '/'")
    t = _check_array(where, "t", traj.t, None)
    if t.shape[0] < 1:
        raise _fail(where, "field 't' is empty")
    if np.any(np.diff(t) <= 0.0):
        raise _fail(where, "field 't' is not strictly increasing")
    for name in ("state", "state_true", "input", "input_meas"):
        _check_array(where, name, getattr(traj, name), t.shape[0])
    _check_traj_attrs(where, traj.attrs)


def validate_dataset(ds: Dataset, where: str = "dataset") -> None:
    """Raise :class:`DatasetError` if ``ds`` does not follow schema v1."""
    if not (isinstance(ds.dt_s, (int, float, np.floating)) and float(ds.dt_s) > 0.0):
        raise _fail(where, f"dt_s must be a positive number, got {ds.dt_s!r}")
    if not isinstance(ds.config, dict):
        raise _fail(where, "config must be a dict")
    seen: set[str] = set()
    for tr in ds.trajectories:
        validate_trajectory(tr, where)
        if tr.id in seen:
            raise _fail(where, f"duplicate trajectory id '{tr.id}'")
        seen.add(tr.id)


# --------------------------------------------------------------------------------------------
# writing


def _attr_value(where: str, key: str, val: Any) -> tuple[Any, bool]:
    """HDF5-storable value for a Python attribute; the bool says it was JSON-encoded."""
    if isinstance(val, (dict, list, tuple)):
        try:
            return json.dumps(val, sort_keys=True), True
        except TypeError as exc:
            raise _fail(where, f"attribute '{key}' is not JSON-serialisable ({exc})") from None
    if isinstance(val, (bool, np.bool_)):
        return np.bool_(val), False
    if isinstance(val, (int, np.integer)):
        return np.int64(val), False
    if isinstance(val, (float, np.floating)):
        return np.float64(val), False
    if isinstance(val, str):
        return val, False
    if isinstance(val, np.ndarray):
        return val, False
    raise _fail(where, f"attribute '{key}' has unsupported type {type(val).__name__}")


def check_writable(path: str | os.PathLike, overwrite: bool = False) -> Path:
    """Fail early (before any work) if ``path`` cannot be written; returns it as a Path.

    :func:`ttutil.outpath.check_output_file`: ``OutputExistsError`` (a ``FileExistsError``) when it
    exists and ``overwrite`` is False; ``OutputPathError`` (an ``OSError``) for a folder, a device, a
    FIFO (even with ``overwrite``) or an unwritable folder.
    """
    return check_output_file(path, overwrite)


class DatasetWriter:
    """Stream trajectories into a schema-v1 file; atomic on :meth:`commit`.

    ```python
    with DatasetWriter(path, dt_s=0.1, config=cfg_dict) as w:
        for traj in trajectories:
            w.add(traj)
        w.commit()          # rename temp -> path; without it (exception, signal) nothing remains
    ```
    """

    def __init__(
        self,
        path: str | os.PathLike,
        dt_s: float,
        config: Mapping[str, Any],
        overwrite: bool = False,
        generator: str = GENERATOR,
        attrs: Mapping[str, Any] | None = None,
    ) -> None:
        self.path = check_writable(path, overwrite)
        if not (float(dt_s) > 0.0):
            raise DatasetError(f"{self.path}: dt_s must be positive, got {dt_s!r}")
        self.overwrite = overwrite
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp_path: Path | None = temp_path_beside(self.path)
        self._ids: set[str] = set()
        try:
            self._h5 = h5py.File(self.tmp_path, "w")
            self._h5.attrs["schema_version"] = np.int64(SCHEMA_VERSION)
            self._h5.attrs["dt_s"] = np.float64(dt_s)
            self._h5.attrs["generator"] = str(generator)
            self._h5.attrs["config"] = json.dumps(dict(config), sort_keys=True)
            self._grp = self._h5.create_group(TRAJ_GROUP)
            self._root_json: list[str] = []
            for key, val in (attrs or {}).items():
                self.set_root_attr(key, val)
        except OSError as exc:  # h5py names the hidden temp file; the user gave self.path
            err = self._os_error(exc)
            self.abort()
            raise err from None
        except BaseException:
            self.abort()
            raise

    def _os_error(self, exc: OSError) -> OutputPathError:
        text = exc.strerror or (str(exc).splitlines() or [type(exc).__name__])[0]
        if self.tmp_path is not None:
            text = text.replace(str(self.tmp_path), str(self.path))
        return OutputPathError(f"cannot write {self.path}: {text}")

    def set_root_attr(self, key: str, val: Any) -> None:
        """An extra root attribute (not one of the schema's own)."""
        if key in _ROOT_RESERVED:
            raise DatasetError(f"{self.path}: root attribute '{key}' is reserved by the schema")
        stored, is_json = _attr_value(f"{self.path}: /", key, val)
        self._h5.attrs[key] = stored
        if is_json and key not in self._root_json:
            self._root_json.append(key)
        self._h5.attrs[_JSON_ATTRS_KEY] = json.dumps(sorted(self._root_json))

    def add(self, traj: Trajectory) -> None:
        if self.tmp_path is None:
            raise RuntimeError("DatasetWriter is closed")
        validate_trajectory(traj, str(self.path))
        if traj.id in self._ids:
            raise DatasetError(f"{self.path}: duplicate trajectory id '{traj.id}'")
        self._ids.add(traj.id)
        where = f"{self.path}: /{TRAJ_GROUP}/{traj.id}"
        g = self._grp.create_group(traj.id)
        for name, (_, names, units) in FIELDS.items():
            d = g.create_dataset(name, data=np.asarray(getattr(traj, name), dtype=np.float64))
            d.attrs["names"] = list(names)
            d.attrs["units"] = list(units)
        json_keys: list[str] = []
        for key, val in traj.attrs.items():
            if key == _JSON_ATTRS_KEY:
                continue
            stored, is_json = _attr_value(where, key, val)
            g.attrs[key] = stored
            if is_json:
                json_keys.append(key)
        g.attrs[_JSON_ATTRS_KEY] = json.dumps(sorted(json_keys))
        try:
            self._h5.flush()  # progress is on disk (in the temp file) as it is made
        except OSError as exc:  # e.g. disk full: name the real path, drop the temp file
            err = self._os_error(exc)
            self.abort()
            raise err from None

    def commit(self) -> Path:
        """Close the temp file and rename it onto the destination. Returns the destination."""
        if self.tmp_path is None:
            raise RuntimeError("DatasetWriter is closed")
        try:
            self._h5.attrs["n_trajectories"] = np.int64(len(self._ids))
            self._h5.close()
        except OSError as exc:
            err = self._os_error(exc)
            self.abort()
            raise err from None
        if self.path.exists() and not self.overwrite:
            self.abort()
            raise FileExistsError(f"{self.path}: appeared while writing; not replaced")
        try:
            replace_into_place(self.tmp_path, self.path)
        except BaseException:
            self.abort()  # the temp file never stays behind
            raise
        self.tmp_path = None
        return self.path

    def abort(self) -> None:
        """Drop the temp file (idempotent)."""
        h5 = getattr(self, "_h5", None)
        if h5 is not None:
            with contextlib.suppress(Exception):
                h5.close()
        if self.tmp_path is not None:
            with contextlib.suppress(FileNotFoundError):
                self.tmp_path.unlink()
            self.tmp_path = None

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # anything not committed (exception, KeyboardInterrupt, SystemExit) is dropped
        self.abort()


def write_dataset(path: str | os.PathLike, dataset: Dataset, overwrite: bool = False) -> Path:
    """Validate ``dataset`` and write it atomically to ``path`` (temp file + ``os.replace``)."""
    p = Path(path)
    validate_dataset(dataset, str(p))
    with DatasetWriter(p, dataset.dt_s, dataset.config, overwrite, dataset.generator, dataset.attrs) as w:
        for tr in dataset.trajectories:
            w.add(tr)
        return w.commit()


# --------------------------------------------------------------------------------------------
# reading


def _py(val: Any) -> Any:
    if isinstance(val, bytes):
        return val.decode()
    if isinstance(val, np.bool_):
        return bool(val)
    if isinstance(val, np.integer):
        return int(val)
    if isinstance(val, np.floating):
        return float(val)
    if isinstance(val, np.ndarray) and val.dtype.kind in "OSU":
        return [_py(v) for v in val.tolist()]
    return val


def _decode_attrs(where: str, h5attrs: h5py.AttributeManager) -> dict[str, Any]:
    raw = {k: _py(v) for k, v in h5attrs.items()}
    json_keys = []
    if _JSON_ATTRS_KEY in raw:
        try:
            json_keys = json.loads(raw.pop(_JSON_ATTRS_KEY))
        except (TypeError, json.JSONDecodeError):
            raise _fail(where, f"attribute '{_JSON_ATTRS_KEY}' is not a JSON list") from None
    for k in json_keys:
        try:
            raw[k] = json.loads(raw[k])
        except (KeyError, TypeError, json.JSONDecodeError):
            raise _fail(where, f"attribute '{k}' is not valid JSON") from None
    return raw


def _read_traj(fname: str, tid: str, g: h5py.Group) -> Trajectory:
    where = f"{fname}: /{TRAJ_GROUP}/{tid}"
    arrays: dict[str, np.ndarray] = {}
    n_rows: int | None = None
    for name, (_, names, units) in FIELDS.items():
        if name not in g:
            raise _fail(where, f"missing field '{name}'")
        d = g[name]
        if not isinstance(d, h5py.Dataset):
            raise _fail(where, f"field '{name}' is not a dataset")
        for akey, want in (("names", names), ("units", units)):
            if akey not in d.attrs:
                raise _fail(where, f"field '{name}' has no '{akey}' attribute")
            got = [str(_py(v)) for v in np.atleast_1d(d.attrs[akey])]
            if tuple(got) != tuple(want):
                raise _fail(where, f"field '{name}' attribute '{akey}' is {got}, expected {list(want)}")
        a = _check_array(where, name, d[()], n_rows)
        if name == "t":
            n_rows = a.shape[0]
            if n_rows < 1:
                raise _fail(where, "field 't' is empty")
            if np.any(np.diff(a) <= 0.0):
                raise _fail(where, "field 't' is not strictly increasing")
        arrays[name] = a
    attrs = _check_traj_attrs(where, _decode_attrs(where, g.attrs))
    return Trajectory(id=tid, attrs=attrs, **arrays)


def read_dataset(path: str | os.PathLike) -> Dataset:
    """Read and validate a schema-v1 dataset. Raises :class:`DatasetError` (one line)."""
    p = Path(path)
    fname = str(p)
    if not p.is_file():
        raise DatasetError(f"{fname}: no such file")
    try:
        h5 = h5py.File(p, "r")
    except OSError as exc:
        raise DatasetError(f"{fname}: not a readable HDF5 file ({str(exc).splitlines()[0]})") from None
    with h5:
        where = f"{fname}: /"
        for key in ("schema_version", "dt_s", "generator", "config"):
            if key not in h5.attrs:
                raise _fail(where, f"missing root attribute '{key}'")
        ver = _py(h5.attrs["schema_version"])
        if isinstance(ver, bool) or not isinstance(ver, int):
            raise _fail(where, f"root attribute 'schema_version' must be an integer, got {ver!r}")
        if ver != SCHEMA_VERSION:
            raise _fail(where, f"schema_version {ver} is not supported (this reader reads {SCHEMA_VERSION})")
        dt_s = _py(h5.attrs["dt_s"])
        if isinstance(dt_s, bool) or not isinstance(dt_s, (int, float)) or not dt_s > 0.0:
            raise _fail(where, f"root attribute 'dt_s' must be a positive number, got {dt_s!r}")
        generator = _py(h5.attrs["generator"])
        if not isinstance(generator, str):
            raise _fail(where, "root attribute 'generator' must be a string")
        try:
            config = json.loads(_py(h5.attrs["config"]))
        except (TypeError, json.JSONDecodeError):
            raise _fail(where, "root attribute 'config' is not valid JSON") from None
        if not isinstance(config, dict):
            raise _fail(where, "root attribute 'config' must be a JSON object")
        if TRAJ_GROUP not in h5 or not isinstance(h5[TRAJ_GROUP], h5py.Group):
            raise _fail(where, f"missing group '/{TRAJ_GROUP}'")
        grp = h5[TRAJ_GROUP]
        trajs = []
        for tid in sorted(grp.keys()):
            g = grp[tid]
            if not isinstance(g, h5py.Group):
                raise _fail(f"{fname}: /{TRAJ_GROUP}/{tid}", "is not a group")
            trajs.append(_read_traj(fname, tid, g))
        extra = {k: v for k, v in _decode_attrs(where, h5.attrs).items() if k not in _ROOT_RESERVED}
    return Dataset(
        dt_s=float(dt_s), config=config, trajectories=trajs, generator=generator, schema_version=ver, attrs=extra
    )


__all__ = [
    "SCHEMA_VERSION",
    "Dataset",
    "DatasetError",
    "DatasetWriter",
    "Trajectory",
    "TrajectoryMeta",
    "check_writable",
    "read_dataset",
    "validate_dataset",
    "validate_trajectory",
    "write_dataset",
]
