"""CasADi (SX) versions of the nominal f_omega and the residual e_omega, exact in float64.

```python
F = nominal_casadi(model)            # Function("f_omega", [z], [omega_next]),  z: (n_in, 1)
E = residual_casadi(model)           # Function("e_omega", [z, w], [e]),        w: (n_w, 1)
n_w = E.size1_in(1)                  # == residual_n_w(model.n_in, cfg.hidden)
X = ackermann_casadi(model)          # Function("f_state", [x, u, omega_next], [x_next]), eq. 4
```

The residual's weights are a *parameter* ``w`` (layout: :func:`training.residual.residual_layout`,
per layer W row-major then b), so online updates (:meth:`OnlineResidual.weights_flat`) need no
rebuild; its input normalisation and output scale are the nominal model's and are baked in.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from training.model import NominalModel
from training.residual import OnlineResidual, ResidualConfig, ResidualNet, residual_layout, residual_n_w
from twin.state import IDELTA, IOMEGA, IPSI, IV, IX, IY, IZETA


def _mlp_sx(x: ca.SX, layers: Sequence[tuple[ca.SX | np.ndarray, ca.SX | np.ndarray]]) -> ca.SX:
    h = x
    for i, (w, b) in enumerate(layers):
        h = ca.mtimes(ca.DM(w) if isinstance(w, np.ndarray) else w, h) + (ca.DM(b) if isinstance(b, np.ndarray) else b)
        if i < len(layers) - 1:
            h = ca.tanh(h)
    return h


def nominal_casadi(model: NominalModel) -> ca.Function:
    """``Function("f_omega", [z], [omega_next])``: eq. 4's MLP row with the model's weights baked in."""
    p = model.numpy_params()
    z = ca.SX.sym("z", model.n_in)
    zn = (z - ca.DM(p["z_mean"])) / ca.DM(p["z_std"])
    y = p["out_mean"] + p["out_std"] * _mlp_sx(zn, p["layers"])
    if model.predict_increment:
        y = y + z[model._omega_index]
    return ca.Function("f_omega", [z], [y], ["z"], ["omega_next"])


def residual_casadi(
    source: NominalModel | OnlineResidual | ResidualNet,
    cfg: ResidualConfig | None = None,
) -> ca.Function:
    """``Function("e_omega", [z, w], [e])`` for the residual MLP (eq. 5), weights as parameter w.

    ``source``: the nominal model (normalisation + n_in; ``cfg.hidden`` gives the sizes) or an
    :class:`OnlineResidual` / :class:`ResidualNet` (its own sizes). ``n_w = F.size1_in(1)``.
    """
    if isinstance(source, OnlineResidual):
        net = source.net
    elif isinstance(source, ResidualNet):
        net = source
    elif isinstance(source, NominalModel):
        net = ResidualNet.for_model(source, cfg or ResidualConfig())
    else:
        raise TypeError(
            f"residual_casadi needs a NominalModel, OnlineResidual or ResidualNet, got {type(source).__name__}"
        )
    n_in, hidden = net.n_in, net.hidden
    n_w = residual_n_w(n_in, hidden)
    z = ca.SX.sym("z", n_in)
    w = ca.SX.sym("w", n_w)
    layers = []
    entries = residual_layout(n_in, hidden)
    for (_wname, wshape, woff), (_bname, _bshape, boff) in zip(entries[::2], entries[1::2], strict=True):
        n_out, n_inp = wshape
        # w holds W row-major; CasADi reshape is column-major, hence the transpose
        wmat = ca.reshape(w[woff : woff + n_out * n_inp], n_inp, n_out).T
        layers.append((wmat, w[boff : boff + n_out]))
    zn = (z - ca.DM(net._np_mean)) / ca.DM(net._np_std)
    e = net.out_scale * _mlp_sx(zn, layers)
    return ca.Function("e_omega", [z, w], [e], ["z", "w"], ["e"])


def ackermann_casadi(model: NominalModel) -> ca.Function:
    """``Function("f_state", [x, u, omega_next], [x_next])``: eq. 4 with the MLP output as input."""
    x = ca.SX.sym("x", 5)
    u = ca.SX.sym("u", 2)
    om = ca.SX.sym("omega_next")
    dt, wheelbase = model.dt_s, model.wheelbase_m
    v, delta = u[IV], u[IDELTA]
    nxt: list[ca.SX] = [ca.SX(0)] * 5  # every row is set below
    nxt[IX] = x[IX] + v * ca.cos(x[IPSI]) * dt
    nxt[IY] = x[IY] + v * ca.sin(x[IPSI]) * dt
    nxt[IPSI] = x[IPSI] + v * ca.tan(delta) * dt / wheelbase
    nxt[IZETA] = x[IZETA] + x[IOMEGA] * dt
    nxt[IOMEGA] = om
    return ca.Function("f_state", [x, u, om], [ca.vertcat(*nxt)], ["x", "u", "omega_next"], ["x_next"])
