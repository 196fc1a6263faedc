"""The simulator behind hop-identify's correction (hop_height.identify.corrected_identify): runs like
a recorded one, of a plant with given values, in the closed-loop core (hop_sim/closed_loop.py: the
rigid-body leg, the controller and the planner of the parameter file, the sensors' noise), and
the hop-identify command, which lives here because it needs them.

A run "like" a recording has its length, its targets (each hop report's target from its
touchdown), the noise and encoder step that hop_height.identify.sensor_noise finds in it, and the
model's ground (config/calibration.yaml's, the one the height map assumes) with its stiffness
scaled (and its damping by the square root, the same damping ratio). It starts as closed_loop
does (a drop onto the ground), not as the recording did.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from hop_height.identify import CorrectionSettings, Recording, overlay_values, sensor_noise, simulated_values
from hop_height.parameters import SPECS as HEIGHT_SPECS
from hop_vmc.config import RobotModel, config_path, load_parameters
from hop_vmc.parameters import value_of


def recording_from_trace(trace: Any) -> Recording:
    """A Recording of a closed_loop Trace (what a bag of the same run would hold)."""
    return Recording(np.array(trace.t_s), np.array(trace.q_rad), np.array(trace.qd_rad_s), np.array(trace.effort_nm),
                     list(trace.phase), [(r[7], r[8]) for r in trace.reports], [(r[5], r[0]) for r in trace.reports])


def target_schedule(rec: Recording, initial_m: float) -> list[tuple[float, float]]:
    """(t from the recording's start [s], target [m]) at each change of the hops' targets."""
    t0 = float(rec.t_s[0])
    out = [(0.0, initial_m)]
    for t_td, target in sorted(rec.targets):
        if np.isfinite(t_td) and np.isfinite(target) and abs(target - out[-1][1]) > 1e-9:
            out.append((max(0.0, float(t_td) - t0), float(target)))
    return out


class ClosedLoopSimulator:
    """hop_height.identify.Simulator over the closed-loop core, for the controller and planner of
    `params` (a flat parameter dict: robot.yaml and its overlays) and the ground of `ground_params`."""

    def __init__(self, params: Mapping[str, Any], ground_params: Mapping[str, Any]) -> None:
        from hop_height.contact import ContactParams
        from hop_height.height_map import load_height_map
        from hop_height.planner_params import planner_params_from_parameters
        from hop_sim.calibrate import ground_from_parameters

        self._params = dict(params)
        self._controller = RobotModel.from_parameters(self._params)
        self._planner = planner_params_from_parameters(
            self._params, load_height_map(str(value_of(self._params, "planner.height_map_file", HEIGHT_SPECS)) or None))
        self._contact = (ContactParams(float(value_of(self._params, "contact.filter_hz", HEIGHT_SPECS)))
                         if bool(value_of(self._params, "contact.estimate", HEIGHT_SPECS)) else None)
        self._ground = ground_from_parameters(ground_params)
        self.runs = 0

    def plant(self, values: Mapping[str, float]) -> RobotModel:
        """The plant simulated for these values: simulated_values' (one rail friction, none negative),
        the rest the parameter file's."""
        flat = dict(self._params)
        flat.update(overlay_values(simulated_values(values), self._controller))
        return RobotModel.from_parameters(flat)

    def __call__(self, values: Mapping[str, float], like: Recording, seed: int, ground_scale: float) -> Recording:
        from hop_sim.closed_loop import Sensing, run_closed_loop

        angle, velocity, counts = sensor_noise(like)
        ground = dataclasses.replace(self._ground, stiffness_n_per_m=self._ground.stiffness_n_per_m * ground_scale,
                                     damping_ns_per_m=self._ground.damping_ns_per_m * np.sqrt(ground_scale))
        initial = (float(sorted(like.targets)[0][1]) if like.targets
                   else float(value_of(self._params, "planner.initial_target_m", HEIGHT_SPECS)))
        duration = float(like.t_s[-1] - like.t_s[0])
        trace = run_closed_loop(self.plant(values), self._controller, self._planner, ground, duration,
                                target_schedule=target_schedule(like, initial), initial_target_m=initial,
                                contact=self._contact,
                                sensing=Sensing(angle_noise_rad=angle, velocity_noise_rad_s=velocity,
                                                counts_per_rev=counts, seed=seed))
        self.runs += 1
        return recording_from_trace(trace)


def correction_settings(path: Path | str | None = None) -> CorrectionSettings:
    """config/identification.yaml's hop_identify.correction.* (the dataclass's defaults where absent)."""
    flat = load_parameters(path or config_path("identification.yaml"), "hop_identify")
    fields = CorrectionSettings.__dataclass_fields__
    values = {name: type(getattr(CorrectionSettings(), name))(flat[f"correction.{name}"])
              for name in fields if f"correction.{name}" in flat}
    return CorrectionSettings(**values)


def main(argv: Sequence[str] | None = None) -> int:
    """hop-identify (hop_height.identify.main) with the simulation-based correction."""
    from hop_height.identify import main as identify_main

    def corrector(params: Mapping[str, Any], settings_file: str) -> tuple[Any, CorrectionSettings]:
        ground = load_parameters(config_path("calibration.yaml"), "hop_calibrate")
        return ClosedLoopSimulator(params, ground), correction_settings(settings_file or None)

    return identify_main(argv, corrector)


if __name__ == "__main__":
    raise SystemExit(main())
