#!/usr/bin/env python3
"""The flight VMC's swing on the leg's effective radial mass (docs/model.md, "Flight VMC").

    .venv/bin/python bench/leg_swing.py [--robot-params config/robot.yaml] [--length 0.5]

The radial mass is 1 / (J_l M(q)^-1 J_l^T) with the trunk free on its rail (M from the rigid-body
model, J_l = dl/ds); with the flight VMC's k and c it gives the swing's frequency and damping ratio.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from hop_vmc.config import RobotModel, config_path, load_parameters
from hop_vmc.kinematics import inverse_kinematics, polar_jacobian


def radial_mass_kg(model: RobotModel, length_m: float) -> float:
    t = model.mass_terms()
    q = inverse_kinematics(model.geometry, length_m, 0.0)
    s1, s2, c12 = math.sin(q[0]), math.sin(q[1]), math.cos(q[0] - q[1])
    mass = np.array([[t.total, t.a1 * s1, t.a2 * s2], [t.a1 * s1, t.b11, t.b12 * c12], [t.a2 * s2, t.b12 * c12, t.b22]])
    j_l = np.r_[0.0, polar_jacobian(model.geometry, q)[0]]
    return float(1.0 / (j_l @ np.linalg.solve(mass, j_l)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot-params", default=str(config_path("robot.yaml")))
    ap.add_argument("--length", type=float, default=0.5, help="leg length [m]")
    args = ap.parse_args()
    params = load_parameters(args.robot_params)
    k, c = float(params["flight_vmc.k_length_n_per_m"]), float(params["flight_vmc.c_length_ns_per_m"])
    point = {**params, **{key: 0.0 for key in params if key.startswith("links.")}}
    for label, p in (("rigid-body leg", params), ("point-mass leg (massless links)", point)):
        m_r = radial_mass_kg(RobotModel.from_parameters(p), args.length)
        print(f"{label}: radial mass {m_r:.3f} kg at l = {args.length} m; k = {k:g} N/m, c = {c:g} N s/m swing at "
              f"{math.sqrt(k / m_r) / (2 * math.pi):.2f} Hz, damping ratio {c / (2 * math.sqrt(k * m_r)):.2f}")


if __name__ == "__main__":
    main()
