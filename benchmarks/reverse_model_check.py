"""Is the shipped nominal model valid in reverse? One-step ``omega_zeta`` error of the trolley in the
twin, driven open loop forward and in reverse (ramp to 0.3 m/s, a slow steering sine), for the shipped
nominal model (trained on datagen's forward-only commands) and for the kinematic trailer about the
rigid axle, ``omega_zeta = (v sin theta - l_fh omega_psi cos theta) / l_axle`` (nav.planner.trailer).

``python -m benchmarks.reverse_model_check`` prints the table in docs/navigation.md (not part of
``make bench``: it measures a model's validity, not a speed).
"""

from __future__ import annotations

import math

import numpy as np

from training.checkpoint import load_nominal
from training.features import FTHETA, frame_features, stack_history
from training.paths import shipped_model_dir
from twin.config import TwinConfig
from twin.params import system_params
from twin.sim import Twin
from twin.state import IDELTA, IOMEGA, IV

TRAILER = "platform_trolley"
SPEED_M_S = 0.3
TICKS = 400


def drive(sign: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """True states (T, 5) and measured inputs (T, 2) of one open-loop run; stops past 1 rad of hitch
    angle (reversing open loop jackknifes)."""
    tw = Twin(TwinConfig(trailer=TRAILER, lidar=False, seed=seed))
    tw.reset(seed=seed)
    rng = np.random.default_rng(seed)
    f_hz, amp_rad = rng.uniform(0.05, 0.15), rng.uniform(0.05, 0.15)
    states, inputs = [], []
    for k in range(TICKS):
        t = k * tw.params.control_dt_s
        obs = tw.step(sign * min(SPEED_M_S, 0.1 * t), amp_rad * math.sin(2.0 * math.pi * f_hz * t))
        states.append(obs.state_true.copy())
        inputs.append(obs.input_meas.copy())
        if abs(obs.hitch_angle_rad) > 1.0:
            break
    return np.array(states), np.array(inputs)


def one_step_errors(sign: float, seeds=(1, 2, 3)) -> dict[str, float]:
    model = load_nominal(shipped_model_dir())
    p = system_params(TRAILER)
    assert p.l_axle_m is not None, f"{TRAILER} has no rigid axle"
    e_nom: list[np.ndarray] = []
    e_kin: list[np.ndarray] = []
    om: list[np.ndarray] = []
    for seed in seeds:
        s, u = drive(sign, seed)
        fr = frame_features(s, u)
        z = stack_history(fr[:-1], model.n_f)  # z_k for k = n_f .. T - 2
        k = np.arange(model.n_f, len(s) - 1)
        keep = np.abs(u[k, IV]) > 0.8 * SPEED_M_S  # at speed, past the ramp
        truth = s[k + 1, IOMEGA]
        th, v = fr[k, FTHETA], u[k, IV]
        om_psi = v * np.tan(u[k, IDELTA]) / p.wheelbase_m
        kin = (v * np.sin(th) - p.l_fh_m * om_psi * np.cos(th)) / p.l_axle_m
        e_nom.append((model.f_omega_numpy(z) - truth)[keep])
        e_kin.append((kin - truth)[keep])
        om.append(truth[keep])

    def rms(parts: list[np.ndarray]) -> float:
        a = np.concatenate(parts)
        return float(np.sqrt(np.mean(a**2)))

    return {"n": float(sum(len(a) for a in om)), "omega": rms(om), "nominal": rms(e_nom), "kinematic": rms(e_kin)}


def main() -> None:
    for sign, name in ((1.0, "forward"), (-1.0, "reverse")):
        r = one_step_errors(sign)
        print(
            f"{name}: n={int(r['n'])} RMS omega {r['omega']:.4f} rad/s; one-step error RMS: nominal "
            f"{r['nominal']:.4f}, kinematic rigid-axle {r['kinematic']:.4f} rad/s"
        )


if __name__ == "__main__":
    main()
