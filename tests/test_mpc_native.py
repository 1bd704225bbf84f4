"""The MPC's compiled glue (nav.mpc.native): same solutions as the numpy path, the
``TRAILER_TWIN_MPC`` switch, one clear line when the glue cannot be built."""

from __future__ import annotations

import numpy as np
import pytest
from mpc_oracle import COST_RTOL, U_TOL, X_TOL
from mpc_standin import standin_mpc

from benchmarks.mpc_bench import bench_course, closed_loop
from nav.mpc import MPCConfig, native


@pytest.fixture(scope="module")
def mpc_w():
    return standin_mpc(cfg=MPCConfig(), glue="c")


def test_closed_loop_equal_to_the_numpy_path(mpc_w):
    """The bench course driven by each glue: the same commands and predictions, step by step."""
    mpc, w = mpc_w
    path, goal, obs = bench_course(mpc.cfg.M)
    runs = {}
    for glue in ("python", "c"):
        mpc.glue = glue
        mpc.reset_warm_start()
        runs[glue] = closed_loop(mpc, path, goal, obs, 60, w, s_e=1.0, sigma_w=2e-3)
    mpc.glue = "c"
    a, b = runs["python"], runs["c"]
    assert len(a.solutions) == len(b.solutions) and all(s.info["glue"] == "c" for s in b.solutions)
    np.testing.assert_allclose(b.inputs, a.inputs, atol=U_TOL)
    for sa, sb in zip(a.solutions, b.solutions, strict=True):
        assert sa.ok == sb.ok and sa.soft == sb.soft
        np.testing.assert_allclose(sb.x_pred, sa.x_pred, atol=X_TOL)
        assert sb.cost == pytest.approx(sa.cost, rel=COST_RTOL, abs=COST_RTOL)


def test_condensed_qp_equal_to_the_numpy_build(mpc_w):
    """The C condensing builds the numpy path's QP (H, g, rows, bounds) to round-off."""
    mpc, w = mpc_w
    path, goal, obs = bench_course(mpc.cfg.M)
    mpc.glue = "c"
    mpc.reset_warm_start()
    closed_loop(mpc, path, goal, obs, 5, w, s_e=1.0, sigma_w=2e-3)
    d_c = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in mpc._native.condense().items()}
    U = mpc._lin.ins[1].reshape(mpc.cfg.N, mpc.layout.nu).T.copy()
    out = mpc._unpack_lin(mpc._lin.outs)
    nat = mpc._native
    u_prev = nat.inputs["u_prev"]
    lb = nat.inputs["lb"].reshape(mpc.cfg.N, -1).T
    ub = nat.inputs["ub"].reshape(mpc.cfg.N, -1).T
    d_np = mpc.condenser.build(
        out, U, lb, ub, mpc.rate, u_prev, nat.dv[1], mpc.yaw_max_rad_s, None, yaw_max0=float(nat.dv[3])
    )
    scale = np.abs(d_np["H"]).max()
    np.testing.assert_allclose(d_c["H"], d_np["H"], atol=1e-12 * scale)
    np.testing.assert_allclose(d_c["g"], d_np["g"], atol=1e-12 * max(1.0, np.abs(d_np["g"]).max()))
    for k in ("rate_rows", "hitch_rows", "yaw_rows", "rate_lo", "rate_hi", "hitch_lo", "yaw_hi", "lbx", "ubx"):
        np.testing.assert_allclose(d_c[k], d_np[k], atol=1e-12, err_msg=k)
    # obstacle rows: the same set per stage (the C glue orders a stage's rows by distance)
    N, nk = mpc.cfg.N, mpc.condenser.n_keep
    for k in range(N):
        ia = np.argsort(d_np["obs_lo"][k * nk : (k + 1) * nk])
        ib = np.argsort(d_c["obs_lo"][k * nk : (k + 1) * nk])
        np.testing.assert_allclose(d_c["obs_lo"][k * nk + ib], d_np["obs_lo"][k * nk + ia], atol=1e-12)
        np.testing.assert_allclose(
            d_c["obs_rows"][k * nk + ib], d_np["obs_rows"][k * nk + ia], atol=1e-12 * max(1.0, scale)
        )


def test_switch_values(monkeypatch):
    monkeypatch.setenv(native.ENV, "fortran")
    with pytest.raises(ValueError, match="TRAILER_TWIN_MPC must be one of auto, c, python"):
        native.requested()
    monkeypatch.setenv(native.ENV, "python")
    assert not native.available()
    monkeypatch.delenv(native.ENV)
    assert native.requested() == "auto"


def test_build_failure_is_one_line_and_auto_falls_back(monkeypatch, tmp_path, capsys):
    """No compiler: ``auto`` warns once (one line) and runs the numpy path, ``c`` raises one line."""
    monkeypatch.setenv("TRAILER_TWIN_CACHE", str(tmp_path))  # no cached glue
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    native.reset()
    try:
        with pytest.raises(RuntimeError, match=r"^nav.mpc: compiled glue unavailable: MPC glue compilation failed"):
            native.available("c")
        native.reset()
        assert not native.available("auto") and not native.available("auto")
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("nav.mpc: compiled glue unavailable (")
        assert "using the numpy path" in err[0]
    finally:
        native.reset()


def test_mpc_falls_back_to_the_numpy_path_when_the_glue_does_not_build(monkeypatch, capsys):
    """A glue that fails to compile: ``MPC(glue="auto")`` solves on the numpy path after one line on
    stderr, ``MPC(glue="c")`` raises one line."""
    monkeypatch.setattr(native, "_source", lambda: "#error deliberately broken glue\n")
    native.reset()
    try:
        mpc, w = standin_mpc(cfg=MPCConfig(), glue="auto")
        assert mpc.glue == "python"
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [e for e in err if e.startswith("nav.mpc: compiled glue unavailable (")] and len(err) == 1
        path, goal, obs = bench_course(mpc.cfg.M)
        sol = closed_loop(mpc, path, goal, obs, 3, w).solutions[-1]
        assert sol.ok and sol.info["glue"] == "python"
        native.reset()
        with pytest.raises(RuntimeError, match="^nav.mpc: compiled glue unavailable: MPC glue compilation failed"):
            standin_mpc(cfg=MPCConfig(), glue="c")
    finally:
        native.reset()
