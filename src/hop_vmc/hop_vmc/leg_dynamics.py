"""The rigid-body leg's equations of motion, term by term: shared by the simulator's integrator
(hop_sim.dynamics) and the planner's ground-force estimate (hop_height.contact). Pure math on
floats or numpy arrays alike (elementwise operations only).

With s = (z, q1, q2), s_i = sin q_i, c_i = cos q_i, w_i = q_i_d^2 and the constants of
RobotModel.mass_terms() (t):

    M(q) s_dd + h(q, q_d) + G(q) = Q

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

from typing import Any

from hop_vmc.config import MassTerms


def mass_entries(t: MassTerms, s1: Any, c1: Any, s2: Any, c2: Any) -> tuple[Any, Any, Any, Any, Any, Any]:
    """The symmetric M(q) as (a, b, c, d, e, f) = [[a, b, c], [b, d, e], [c, e, f]]."""
    return t.total, t.a1 * s1, t.a2 * s2, t.b11, t.b12 * (c1 * c2 + s1 * s2), t.b22


def bias_terms(t: MassTerms, g: float, s1: Any, c1: Any, s2: Any, c2: Any, w1: Any, w2: Any) -> tuple[Any, Any, Any]:
    """h + G, the velocity-product and gravity terms of the three equations."""
    s12 = s1 * c2 - c1 * s2
    return (t.total * g + (t.a1 * c1 * w1 + t.a2 * c2 * w2), t.a1 * g * s1 + t.b12 * s12 * w2,
            t.a2 * g * s2 - t.b12 * s12 * w1)
