"""datagen.io: schema v1 round trip, validation on load, atomic writes."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from datagen.io import (
    SCHEMA_VERSION,
    Dataset,
    DatasetError,
    DatasetWriter,
    Trajectory,
    read_dataset,
    write_dataset,
)
from twin.state import INPUT_NAMES, STATE_NAMES


def _traj(tid: str, n: int = 20, seed: int = 0, **extra) -> Trajectory:
    rng = np.random.default_rng(seed)
    attrs = dict(
        trailer="platform_trolley",
        payload_kg=10.0,
        friction=0.8,
        terrain="flat",
        seed=seed,
        wheelbase_m=0.549,
        l_fh_m=0.3,
        l_hr_m=0.6,
    )
    attrs.update(extra)
    return Trajectory(
        id=tid,
        t=np.arange(n) * 0.1,
        state=rng.normal(size=(n, len(STATE_NAMES))),
        state_true=rng.normal(size=(n, len(STATE_NAMES))),
        input=rng.normal(size=(n, len(INPUT_NAMES))),
        input_meas=rng.normal(size=(n, len(INPUT_NAMES))),
        attrs=attrs,
    )


def _ds(n_traj: int = 3) -> Dataset:
    trajs = [
        _traj(f"{i:05d}", n=10 + i, seed=i, push={"n": i, "force_n": [1.0, 2.0]}, cut=i == 1) for i in range(n_traj)
    ]
    return Dataset(
        dt_s=0.1,
        config={"seed": 7, "trailers": ["platform_trolley"]},
        trajectories=trajs,
        attrs={"events": [{"id": "00001", "reason": "jackknife"}], "note": "x"},
    )


def test_round_trip(tmp_path: Path) -> None:
    ds = _ds()
    out = write_dataset(tmp_path / "d.h5", ds)
    back = read_dataset(out)
    assert back.schema_version == SCHEMA_VERSION
    assert back.dt_s == 0.1 and back.config == ds.config
    assert back.ids() == ds.ids()
    assert back.attrs == ds.attrs
    for a, b in zip(ds, back, strict=False):
        for name in ("t", "state", "state_true", "input", "input_meas"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
            assert getattr(b, name).dtype == np.float64
        assert b.attrs == a.attrs  # includes the JSON-encoded dict and the bool
        assert isinstance(b.attrs["seed"], int) and isinstance(b.attrs["cut"], bool)
    with h5py.File(out) as h5:
        assert h5.attrs["schema_version"] == 1
        assert list(h5["trajectories/00000/state"].attrs["names"]) == list(STATE_NAMES)
        assert json.loads(h5.attrs["config"]) == ds.config
    assert [t.id for t in back.iter_trajectories(cut=True)] == ["00001"]


def test_no_overwrite_and_no_temp_left(tmp_path: Path) -> None:
    p = tmp_path / "d.h5"
    write_dataset(p, _ds(1))
    with pytest.raises(FileExistsError):
        write_dataset(p, _ds(2))
    assert len(read_dataset(p)) == 1
    write_dataset(p, _ds(2), overwrite=True)
    assert len(read_dataset(p)) == 2
    assert sorted(x.name for x in tmp_path.iterdir()) == ["d.h5"]


def test_interrupted_writer_leaves_nothing(tmp_path: Path) -> None:
    p = tmp_path / "d.h5"
    with pytest.raises(KeyboardInterrupt), DatasetWriter(p, 0.1, {}) as w:
        w.add(_traj("a"))
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_invalid_object_is_not_written(tmp_path: Path) -> None:
    bad = _traj("a")
    bad.state = bad.state[:, :4]
    with pytest.raises(DatasetError, match=r"'a'.*field 'state' has shape"):
        write_dataset(tmp_path / "d.h5", Dataset(0.1, {}, [bad]))
    assert list(tmp_path.iterdir()) == []


def _corrupt(tmp_path: Path, edit) -> Path:
    p = write_dataset(tmp_path / "d.h5", _ds(2))
    with h5py.File(p, "a") as h5:
        edit(h5)
    return p


@pytest.mark.parametrize(
    "edit, pattern",
    [
        (lambda h: h.attrs.__setitem__("schema_version", 2), r"/: schema_version 2 is not supported"),
        (lambda h: h.attrs.__delitem__("dt_s"), r"missing root attribute 'dt_s'"),
        (lambda h: h.attrs.__setitem__("config", "{oops"), r"'config' is not valid JSON"),
        (
            lambda h: h["trajectories/00001"].__delitem__("input_meas"),
            r"/trajectories/00001: missing field 'input_meas'",
        ),
        (
            lambda h: h["trajectories/00000"].attrs.__delitem__("l_hr_m"),
            r"/trajectories/00000: missing attribute 'l_hr_m'",
        ),
        (lambda h: h["trajectories/00000"].attrs.__setitem__("seed", "x"), r"attribute 'seed' must be an integer"),
        (
            lambda h: h["trajectories/00000/state"].attrs.__setitem__("units", ["m"] * 5),
            r"field 'state' attribute 'units'",
        ),
        (lambda h: h["trajectories/00000/input"].attrs.__delitem__("names"), r"field 'input' has no 'names'"),
    ],
)
def test_reader_names_the_problem(tmp_path: Path, edit, pattern: str) -> None:
    p = _corrupt(tmp_path, edit)
    with pytest.raises(DatasetError, match=pattern) as ei:
        read_dataset(p)
    assert str(p) in str(ei.value) and "\n" not in str(ei.value)


def test_reader_checks_dtype_and_shape(tmp_path: Path) -> None:
    def f32(h):
        g = h["trajectories/00000"]
        d = g["state_true"][()].astype(np.float32)
        attrs = dict(g["state_true"].attrs)
        del g["state_true"]
        g["state_true"] = d
        g["state_true"].attrs.update(attrs)

    (tmp_path / "a").mkdir()
    with pytest.raises(DatasetError, match=r"field 'state_true' has dtype float32"):
        read_dataset(_corrupt(tmp_path / "a", f32))

    def short(h):
        g = h["trajectories/00001"]
        d = g["input"][()][:-1]
        attrs = dict(g["input"].attrs)
        del g["input"]
        g["input"] = d
        g["input"].attrs.update(attrs)

    (tmp_path / "b").mkdir()
    with pytest.raises(DatasetError, match=r"field 'input' has 10 rows, 't' has 11"):
        read_dataset(_corrupt(tmp_path / "b", short))


def test_reader_rejects_non_hdf5(tmp_path: Path) -> None:
    p = tmp_path / "x.h5"
    p.write_text("not hdf5")
    with pytest.raises(DatasetError, match="not a readable HDF5 file"):
        read_dataset(p)
    with pytest.raises(DatasetError, match="no such file"):
        read_dataset(tmp_path / "missing.h5")


def test_trajectory_meta_is_the_typed_record_of_the_required_attributes(tmp_path: Path) -> None:
    from datagen.io import TrajectoryMeta

    p = write_dataset(tmp_path / "m.h5", _ds(2))
    meta = read_dataset(p).trajectories[1].meta
    assert meta == TrajectoryMeta("platform_trolley", 10.0, 0.8, "flat", 1, 0.549, 0.3, 0.6)
    assert isinstance(meta.seed, int) and list(meta.to_attrs())[:2] == ["trailer", "payload_kg"]
    assert "payload_position_m" not in meta.to_attrs()  # not recorded (a bag's trajectory)
    placed = _traj("p", payload_position_m=[0.1, 0.0, 0.02]).meta
    assert placed.payload_position_m == (0.1, 0.0, 0.02) and placed.to_attrs()["payload_position_m"] == [0.1, 0.0, 0.02]
    # the payload's range is the twin's one check (twin.config.check_payload_kg)
    with pytest.raises(DatasetError, match=r"^trajectory 'x': attribute payload_kg = 500.0 is outside \[0, 300\] kg"):
        TrajectoryMeta.from_attrs(_traj("x", payload_kg=500.0).attrs, "trajectory 'x'")
