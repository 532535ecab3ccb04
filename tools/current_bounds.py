"""The size of what the plant neglects of a current field, measured along a run's recorded paths.

    python tools/current_bounds.py RUN_DIR [--hull-m 2.0]

The plant holds each vehicle's V_c over a control step and evaluates it at the centre of mass only
(docs/equations.md, "Current fields"). This prints, per run, the largest value over the vehicles and samples of:

* ``|dV_c/dt|`` along each vehicle's path (from the recorded current_world) and the force M_A dV_c/dt it would
  add (the added-mass reaction to the water's acceleration that the zero-order hold drops);
* the velocity gradient ``|grad V|`` at the vehicles (central differences of the field, 1 cm) and the yaw moment
  of the sway damping spread along the hull in that gradient, d22 |grad V| L^2 / 12 (strip theory);
* the water's rotation rate omega / 2 at the vehicles and the yaw-damping moment d33 omega / 2 it would add.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from auv_mujoco.scenario.load import load_scenario
from auv_mujoco.world.currents import make_current


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--hull-m", type=float, default=2.0, help="hull length L (models/auv: 2 m)")
    args = ap.parse_args(argv)
    sc = load_scenario(args.run_dir / "scenario.toml")
    a = np.load(args.run_dir / "trajectory.npz")
    t, eta, cur = a["t_s"], a["eta"], a["current_world"]
    if cur.ndim == 2:
        cur = np.broadcast_to(cur[:, None, :], eta.shape)
    dt = float(np.diff(t).min())
    dvdt = np.linalg.norm(np.diff(cur[..., :2], axis=0), axis=-1) / dt  # (K - 1, M)
    added = np.array([[f.vehicle.m11_kg - f.vehicle.rigid_mass_kg, f.vehicle.m22_kg - f.vehicle.rigid_mass_kg]
                      for f in sc.followers])
    f_hold = dvdt * added.max(axis=1)
    print(f"max |dV_c/dt| along the paths  {dvdt.max():.4f} m/s^2   M_A dV_c/dt <= {f_hold.max():.2f} N")
    model = make_current(sc.current, dt_s=sc.simulation.control_period_s, seed=sc.simulation.seed)
    if not hasattr(model, "velocity_world") or not callable(model.velocity_world):
        print("uniform in space: no gradient over the hull, no rotation of the water")
        return 0
    step = max(1, len(t) // 400)
    h = 0.01
    grad_max = omega_max = 0.0
    for k in range(0, len(t), step):
        x, y = eta[k, :, 0], eta[k, :, 1]
        gx = (model.velocity_world(x + h, y, t[k]) - model.velocity_world(x - h, y, t[k]))[:, :2] / (2 * h)
        gy = (model.velocity_world(x, y + h, t[k]) - model.velocity_world(x, y - h, t[k]))[:, :2] / (2 * h)
        grad = np.stack([gx, gy], axis=-1)  # (M, 2, 2): d v_a / d x_b
        grad_max = max(grad_max, float(np.linalg.norm(grad, ord=2, axis=(1, 2)).max()))
        omega_max = max(omega_max, float(np.abs(gx[:, 1] - gy[:, 0]).max()))
    d22 = max(f.vehicle.d_lin[1] for f in sc.followers)
    d33 = max(f.vehicle.d_lin[2] for f in sc.followers)
    big_l = args.hull_m
    print(f"max |grad V| at the vehicles    {grad_max:.4f} 1/s      d22 |grad V| L^2 / 12 <= "
          f"{d22 * grad_max * big_l**2 / 12:.2f} N m")
    print(f"max omega / 2 at the vehicles   {omega_max / 2:.4f} rad/s    d33 omega / 2 <= {d33 * omega_max / 2:.2f} N m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
