"""The hopping state machine (paper section 4.2, Fig. 6) as data. Pure Python.

More in docs/architecture.md, "Notes by module".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum
from typing import Callable

from hop_height.parameters import SPECS
from hop_vmc.parameters import SPECS as VMC_SPECS
from hop_vmc.parameters import Binding


class Phase(str, Enum):
    FLIGHT = "flight"
    TOUCHDOWN = "touchdown"
    BOTTOM = "bottom"
    TAKEOFF = "takeoff"
    LIFTOFF = "liftoff"
    STOPPED = "stopped"   # the run is over: no more planning, no more hop reports


_MACHINE_FIELDS = ("touchdown_compression_m", "bottom_speed_m_s", "bottom_dwell_s", "liftoff_length_m", "min_flight_s",
                   "touchdown_timeout_s", "takeoff_timeout_s", "touchdown_force_n", "liftoff_force_n")
#: Each field's parameter: state_machine.<field>, and the flight VMC's length
MACHINE = Binding({**VMC_SPECS, **SPECS}, {"flight_length_m": ("flight_vmc.leg_length_m", float),
                                          **{f: (f"state_machine.{f}", float) for f in _MACHINE_FIELDS}})


@dataclass(frozen=True)
class StateMachineParams:
    """Thresholds [m, m/s] and times [s] of the transitions (defaults and ranges: MACHINE)."""

    flight_length_m: float = MACHINE.default("flight_length_m")
    touchdown_compression_m: float = MACHINE.default("touchdown_compression_m")
    bottom_speed_m_s: float = MACHINE.default("bottom_speed_m_s")
    bottom_dwell_s: float = MACHINE.default("bottom_dwell_s")
    liftoff_length_m: float = MACHINE.default("liftoff_length_m")
    min_flight_s: float = MACHINE.default("min_flight_s")
    touchdown_timeout_s: float = MACHINE.default("touchdown_timeout_s")
    takeoff_timeout_s: float = MACHINE.default("takeoff_timeout_s")
    touchdown_force_n: float = MACHINE.default("touchdown_force_n")
    liftoff_force_n: float = MACHINE.default("liftoff_force_n")

    @property
    def touchdown_length_m(self) -> float:
        """A leg shorter than this is compressed: on the ground (the flight length less the
        touchdown compression)."""
        return self.flight_length_m - self.touchdown_compression_m

    def __post_init__(self) -> None:
        MACHINE.check(self)
        if self.liftoff_force_n >= self.touchdown_force_n:
            raise ValueError(f"StateMachineParams.liftoff_force_n ({self.liftoff_force_n} N) must be below "
                             f"touchdown_force_n ({self.touchdown_force_n} N)")
        if self.liftoff_length_m <= self.flight_length_m:
            raise ValueError(f"StateMachineParams.liftoff_length_m ({self.liftoff_length_m}) must exceed "
                             f"flight_length_m ({self.flight_length_m})")


@dataclass(frozen=True)
class Inputs:
    """One sample of what the encoders tell."""

    t_s: float
    leg_length_m: float
    trunk_rate_m_s: float
    contact_force_n: float = math.nan    # vertical ground force on the toe, estimated and low-passed [N]; NaN: none
    contact_force_raw_n: float = math.nan  # the same unfiltered, mean of the last sample interval [N]


@dataclass(frozen=True)
class MachineState:
    phase: Phase = Phase.FLIGHT
    entered_s: float = 0.0
    slow_since_s: float | None = None       # touchdown: the trunk slow since (the bottom's dwell)
    unloaded: bool = False                  # takeoff: the last sample's unfiltered force below the liftoff threshold


Guard = Callable[[MachineState, Inputs, StateMachineParams], bool]


def _touched_down(s: MachineState, x: Inputs, p: StateMachineParams) -> bool:
    if x.t_s - s.entered_s < p.min_flight_s:
        return False
    if math.isfinite(x.contact_force_n):
        return x.contact_force_n > p.touchdown_force_n
    return x.leg_length_m < p.touchdown_length_m


def _at_bottom(s: MachineState, x: Inputs, p: StateMachineParams) -> bool:
    dwelled = s.slow_since_s is not None and x.t_s - s.slow_since_s >= p.bottom_dwell_s
    return dwelled or x.trunk_rate_m_s > p.bottom_speed_m_s


def _touchdown_timed_out(s: MachineState, x: Inputs, p: StateMachineParams) -> bool:
    return x.t_s - s.entered_s >= p.touchdown_timeout_s


def _lifted_off(s: MachineState, x: Inputs, p: StateMachineParams) -> bool:
    # unfiltered: the low-pass would add its ~3 ms lag to the flight time; a false liftoff in
    # stance needs a noise excursion of hundreds of newtons. With the leg still shorter than its
    # flight length (the thrust extends it from the bottom, ~0.3 m; the foot leaves at 0.56-0.59 m
    # on every plant measured) the force must stay low for a second sample: a one-sample dip of
    # the estimate there (seen after a late cycle, 14 ms into a takeoff: a "flight" in stance and
    # a touchdown declared with the foot on the ground) is no liftoff, a ground that went away
    # under a compressed leg is one, a sample later (the liftoff's time comes from the force's
    # history, hop_height.liftoff, not from this sample)
    return x.leg_length_m >= p.liftoff_length_m or (
        _unloaded(x, p) and (x.leg_length_m > p.flight_length_m or s.unloaded))


def _unloaded(x: Inputs, p: StateMachineParams) -> bool:
    return math.isfinite(x.contact_force_raw_n) and x.contact_force_raw_n < p.liftoff_force_n


def _takeoff_timed_out(s: MachineState, x: Inputs, p: StateMachineParams) -> bool:
    return x.t_s - s.entered_s >= p.takeoff_timeout_s


def _always(s: MachineState, x: Inputs, p: StateMachineParams) -> bool:
    return True


#: phase -> ordered (guard, next phase); the first guard that holds fires.
TRANSITIONS: dict[Phase, tuple[tuple[Guard, Phase], ...]] = {
    Phase.FLIGHT: ((_touched_down, Phase.TOUCHDOWN),),
    Phase.TOUCHDOWN: ((_at_bottom, Phase.BOTTOM), (_touchdown_timed_out, Phase.BOTTOM)),
    Phase.BOTTOM: ((_always, Phase.TAKEOFF),),
    Phase.TAKEOFF: ((_lifted_off, Phase.LIFTOFF), (_takeoff_timed_out, Phase.TOUCHDOWN)),
    Phase.LIFTOFF: ((_always, Phase.FLIGHT),),
    Phase.STOPPED: (),
}


def step(state: MachineState, inputs: Inputs, params: StateMachineParams) -> MachineState:
    """The next state after one sample; a new phase starts with entered_s = inputs.t_s."""
    if not (math.isfinite(inputs.t_s) and math.isfinite(inputs.leg_length_m)
            and math.isfinite(inputs.trunk_rate_m_s) and not math.isinf(inputs.contact_force_n)
            and not math.isinf(inputs.contact_force_raw_n)):
        return state  # a non-finite sample carries no information; keep the phase
    for guard, nxt in TRANSITIONS[state.phase]:
        if guard(state, inputs, params):
            return MachineState(phase=nxt, entered_s=inputs.t_s)
    if state.phase is Phase.TAKEOFF:
        unloaded = _unloaded(inputs, params)
        if unloaded != state.unloaded:
            return replace(state, unloaded=unloaded)
    if state.phase is Phase.TOUCHDOWN:
        slow = abs(inputs.trunk_rate_m_s) < params.bottom_speed_m_s
        if slow and state.slow_since_s is None:
            return replace(state, slow_since_s=inputs.t_s)
        if not slow and state.slow_since_s is not None:
            return replace(state, slow_since_s=None)
    return state
