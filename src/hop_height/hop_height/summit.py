"""Summit height from the flight time (paper eq. 13). Pure numpy.

The flight lasts dT from liftoff to touchdown; the trunk lands dh lower than it took off
(dh = h_liftoff - h_touchdown, both measured from the encoders as the hip's height above the toe).
With one deceleration g' up and down, the rise h above the liftoff point satisfies

    sqrt(2 h / g') + sqrt(2 (h + dh) / g') = dT,

whose first-order solution is the paper's eq. 13:  h = g'/2 (dT/2 - dh / (g' dT))^2.

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def _check(flight_time_s: FloatArray, *accelerations: float) -> FloatArray:
    dt = np.asarray(flight_time_s, dtype=float)
    if not np.all(np.isfinite(dt)) or np.any(dt <= 0.0):
        raise ValueError(f"flight time must be finite and > 0, got {flight_time_s}")
    for acc in accelerations:
        if not np.isfinite(acc) or acc <= 0.0:
            raise ValueError(f"accelerations must be finite and > 0, got {acc}")
    return dt


def summit_from_flight_time(flight_time_s: FloatArray, drop_m: FloatArray, g_prime_m_s2: float) -> FloatArray:
    """Eq. 13: h = g'/2 (dT/2 - dh/(g' dT))^2 [m]; drop_m = dh, positive when landing lower."""
    dt = _check(flight_time_s, g_prime_m_s2)
    rise_time = dt / 2.0 - np.asarray(drop_m, dtype=float) / (g_prime_m_s2 * dt)
    return 0.5 * g_prime_m_s2 * rise_time ** 2


def summit_asymmetric(flight_time_s: FloatArray, drop_m: FloatArray, g_up_m_s2: float,
                      g_down_m_s2: float) -> FloatArray:
    """Exact rise [m] for different up and down accelerations (rail friction); NaN if the flight
    is too short for the drop (no ballistic arc fits)."""
    dt = _check(flight_time_s, g_up_m_s2, g_down_m_s2)
    dh = np.asarray(drop_m, dtype=float)
    a2, b2 = 2.0 / g_up_m_s2, 2.0 / g_down_m_s2
    a = np.sqrt(a2)
    qa, qb, qc = b2 - a2, 2.0 * dt * a, b2 * dh - dt * dt
    if abs(qa) < 1e-12:
        x = -qc / qb
    else:
        disc = qb * qb - 4.0 * qa * qc
        x = (-qb + np.sqrt(np.where(disc >= 0.0, disc, np.nan))) / (2.0 * qa)
    x = np.where(x >= 0.0, x, np.nan)
    return x * x
