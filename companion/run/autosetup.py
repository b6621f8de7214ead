"""What the companion sets up from its autopilot at start: the guidance keys left `auto`.

`guidance.velocity_setpoint: auto` and `guidance.crab_source: auto` (the defaults) are
decided from two of the autopilot's parameters, asked for with PARAM_REQUEST_READ when the
autopilot is found (docs/MAVLINK.md "What the companion reads at start"):

| evidence | velocity_setpoint |
|---|---|
| FRAME_CONFIG of a frame that pushes sideways (`SUB_FRAMES`) | `path` |
| FRAME_CONFIG of a frame without lateral thrust, or a value not in `SUB_FRAMES` | `surge` |
| no FRAME_CONFIG (an autopilot that answers other parameters), not ArduPilot | `surge` |
| no parameter answered within `SETUP_WAIT_S` | `surge`, with a warning |

ArduSub's FRAME_CONFIG values and what each frame's allocation drives
(ArduSub/Parameters.cpp, libraries/AP_Motors/AP_Motors6DOF.h `sub_frame_t` and
AP_Motors6DOF.cpp `setup_motors`, ArduPilot master, July 2025): 0 BlueROV1 (motor 6
lateral), 1 Vectored, 2 Vectored-6DOF (the four vectored thrusters), 3 Vectored-6DOF-90
(motors 4 and 5 lateral) and 6 SimpleROV-5 (motor 5 lateral) push sideways; 4 SimpleROV-3
(two forward / yaw thrusters and a vertical one: the Girona 500 of the paper) and 5
SimpleROV-4 (its four thrusters: ArduSub drives a fifth, lateral one it does not have)
do not; 7 Custom is built as SimpleROV-3 in this source, without lateral thrust.

Whether VFR_HUD's airspeed is a speed through the water (`Airspeed`): ArduPilot's
`GCS_MAVLINK::vfr_hud_airspeed` sends its primary airspeed sensor's reading when that is
healthy and otherwise the GPS ground speed. Its only sensor that measures speed through the
water is ARSPD_TYPE 13 (NMEA water speed, a boat's speed log); so

| evidence | Airspeed | crab_source |
|---|---|---|
| ArduPilot, ARSPD_TYPE 13 | `WATER` | `current` (docs/MODEL.md §8 (C1)-(C4)) |
| ArduPilot, any other ARSPD_TYPE, or none | `NOT_WATER` | `current` (sway fit: MODEL.md §13.8) |
| not ArduPilot, or no parameter answered | `UNKNOWN` | `measured` |

Measured on ArduSub SITL (`--model vectored`, ARSPD_TYPE 0): held still in a 1 m/s current
its airspeed reads 0.01-0.03 m/s, drifting disarmed with it 0.995 m/s against a ground
speed of 0.996-1.04 m/s: the GPS ground speed, not the 1 m/s and 0 m/s through the water.
With SITL's own simulated pitot (ARSPD_TYPE 100) it read anything from 0.1 to 1.07 m/s held
still in that current: not a speed through the water either.
A check of the airspeed against the ground speed over time could not tell them apart in
still water, where both agree, so the parameter is the evidence. With `NOT_WATER` the
airspeed is not paired with the samples (`companion.run.navigation`), so the current
estimate is the sway fit (docs/MODEL.md §9), which a disarmed drift starts with the
current and which keeps it on straight legs (§13.8): the crab from it beat the paper's
measured crab on the real ArduSub flying the Girona 500 (1 m/s across, a drifting start:
RMS 0.22 against 0.49 m, max 0.99 against 1.21 m), and while it is not valid the law falls
back to the measured crab itself. With `UNKNOWN` the airspeed is paired, as before this
setup existed, and the crab is the paper's measured one. An explicit key is used as given;
the airspeed's verdict still decides the pairing.

The setup is decided once per run: when both parameters have answered, or when
`SETUP_WAIT_S` has passed (requests resent every `RESEND_S`; ArduPilot drops a request it
has no room for and does not answer one for a parameter it does not have). Until then the
companion does not engage. Wall time (`now`) drives the wait; nothing here reads a clock.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Final

from companion.core.guidance_params import CrabSource, GuidanceParams, VelocitySetpoint
from companion.mavlink.encode import param_request_read_message
from companion.run.engage import Level
from companion.run.operator import Send
from companion.settings import FromAutopilot

#: The parameters the setup reads.
FRAME_CONFIG: Final = "FRAME_CONFIG"
ARSPD_TYPE: Final = "ARSPD_TYPE"
SETUP_PARAMS: Final = (FRAME_CONFIG, ARSPD_TYPE)
#: ArduSub's FRAME_CONFIG -> (frame name, whether its thrusters push sideways) (module
#: docstring).
SUB_FRAMES: Final[Mapping[int, tuple[str, bool]]] = {
    0: ("BlueROV1", True),
    1: ("Vectored", True),
    2: ("Vectored-6DOF", True),
    3: ("Vectored-6DOF-90", True),
    4: ("SimpleROV-3", False),
    5: ("SimpleROV-4", False),
    6: ("SimpleROV-5", True),
    7: ("Custom", False),
}
#: ArduPilot's ARSPD_TYPE of its speed-through-the-water sensor (AP_Airspeed_Params.cpp).
ARSPD_TYPE_NMEA_WATER_SPEED: Final = 13
#: HEARTBEAT.autopilot of ArduPilot (MAV_AUTOPILOT_ARDUPILOTMEGA).
MAV_AUTOPILOT_ARDUPILOTMEGA: Final = 3
#: Longest wall time the setup waits for the parameters (s).
SETUP_WAIT_S: Final = 5.0
#: Unanswered requests are sent again after this much wall time (s).
RESEND_S: Final = 1.0


class Airspeed(enum.Enum):
    """What VFR_HUD's airspeed is (module docstring)."""

    WATER = "water"  # a speed through the water
    NOT_WATER = "not_water"  # the autopilot says it is not one (GPS ground speed, a pitot)
    UNKNOWN = "unknown"  # no evidence either way

    @property
    def paired(self) -> bool:
        """Whether navigation samples carry it as the speed through the water."""
        return self is not Airspeed.NOT_WATER


@dataclass(frozen=True, slots=True)
class Setup:
    """The decision: the two guidance keys, the airspeed's verdict, and the line that says
    what was chosen and why (`level` WARNING when it is a fallback for missing answers)."""

    velocity_setpoint: VelocitySetpoint
    crab_source: CrabSource
    airspeed: Airspeed
    text: str
    level: Level = Level.INFO
    #: the frame pushes sideways (FRAME_CONFIG), whatever setpoint is configured: its sway
    #: through the water is not ~0, so the current estimate takes no sway rows from it
    sideways: bool = False


def _frame(value: float | None, *, ardupilot: bool, answered: bool) -> tuple[VelocitySetpoint, str]:
    if not ardupilot:
        return VelocitySetpoint.SURGE, "not ArduPilot: no frame to read"
    if value is None:
        if answered:
            return VelocitySetpoint.SURGE, "no FRAME_CONFIG: not an ArduSub"
        return VelocitySetpoint.SURGE, "no FRAME_CONFIG answer"
    number = round(value) if math.isfinite(value) else -1
    known = SUB_FRAMES.get(number)
    if known is None:
        return VelocitySetpoint.SURGE, f"FRAME_CONFIG {value:g}: a frame not known here"
    name, sideways = known
    if sideways:
        return VelocitySetpoint.PATH, f"FRAME_CONFIG {number} {name}: pushes sideways"
    return VelocitySetpoint.SURGE, f"FRAME_CONFIG {number} {name}: no lateral thrust"


def airspeed_verdict(
    arspd_type: float | None, *, ardupilot: bool, answered: bool
) -> tuple[Airspeed, str]:
    """What VFR_HUD's airspeed is, and why (module docstring)."""
    if not ardupilot:
        return Airspeed.UNKNOWN, "not ArduPilot: airspeed not known to be through the water"
    if arspd_type is None:
        if answered:
            return Airspeed.NOT_WATER, "no ARSPD_TYPE: VFR_HUD airspeed is GPS ground speed"
        return Airspeed.UNKNOWN, "no ARSPD_TYPE answer"
    if round(arspd_type) == ARSPD_TYPE_NMEA_WATER_SPEED:
        return Airspeed.WATER, "ARSPD_TYPE 13: VFR_HUD airspeed is the speed through the water"
    return (
        Airspeed.NOT_WATER,
        f"ARSPD_TYPE {arspd_type:g}: VFR_HUD airspeed is not a speed through the water",
    )


def decide(
    guidance: GuidanceParams,
    auto: FromAutopilot,
    values: Mapping[str, float],
    *,
    ardupilot: bool,
    answered: bool,
    wait_s: float = SETUP_WAIT_S,
) -> Setup:
    """The setup from the parameters that arrived (`values`; `answered`: the autopilot
    answered some parameter request, so a missing one is one it does not have). Pure."""
    setpoint, frame_why = _frame(values.get(FRAME_CONFIG), ardupilot=ardupilot, answered=answered)
    sideways = setpoint is VelocitySetpoint.PATH
    airspeed, air_why = airspeed_verdict(
        values.get(ARSPD_TYPE), ardupilot=ardupilot, answered=answered
    )
    crab = CrabSource.MEASURED if airspeed is Airspeed.UNKNOWN else CrabSource.CURRENT
    if not auto.velocity_setpoint:
        setpoint, frame_why = guidance.velocity_setpoint, "configured"
    if not auto.crab_source:
        crab, air_why = guidance.crab_source, f"configured; {air_why}"
    text = f"velocity_setpoint {setpoint.value} ({frame_why}); crab_source {crab.value} ({air_why})"
    level = Level.INFO
    if ardupilot and not answered and (auto.velocity_setpoint or auto.crab_source):
        level = Level.WARNING
        text = f"no parameter answered within {wait_s:g} s: {text}"
    return Setup(setpoint, crab, airspeed, text, level, sideways)


class AutopilotSetup:
    """The requests, the answers and the deadline of one run's setup (module docstring).
    `start` when the autopilot is found, `on_param` for every PARAM_VALUE from it, `tick`
    with the wall time; `result` is the decision once made (None until then)."""

    def __init__(
        self,
        guidance: GuidanceParams,
        auto: FromAutopilot,
        *,
        send: Send,
        wait_s: float = SETUP_WAIT_S,
        resend_s: float = RESEND_S,
        also_request: tuple[str, ...] = (),
    ) -> None:
        self.also_request = also_request
        self.guidance = guidance
        self.auto = auto
        self.send = send
        self.wait_s = wait_s
        self.resend_s = resend_s
        self.result: Setup | None = None
        self.values: dict[str, float] = {}
        self._target: tuple[int, int] | None = None
        self._ardupilot = False
        self._answered = False
        self._deadline_s = math.inf
        self._next_send_s = math.inf

    def start(self, system_id: int, component_id: int, autopilot: int, now: float) -> Setup | None:
        """The autopilot was found: ask (an ArduPilot) or decide at once (any other)."""
        if self.result is not None or self._target is not None:
            return None
        self._target = (system_id, component_id)
        self._ardupilot = autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA
        if not self._ardupilot:
            return self._decide()
        self._deadline_s = now + self.wait_s
        self._request(now)
        return None

    def on_param(self, name: str, value: float) -> Setup | None:
        """A PARAM_VALUE from the autopilot; the decision when it completes the set."""
        if self.result is not None or self._target is None:
            return None
        self._answered = True
        if name in SETUP_PARAMS:
            self.values[name] = value
        if all(n in self.values for n in SETUP_PARAMS):
            return self._decide()
        return None

    def tick(self, now: float) -> Setup | None:
        """Resend what is unanswered; the decision once the wait is over."""
        if self.result is not None or self._target is None:
            return None
        if now >= self._deadline_s:
            return self._decide()
        if now >= self._next_send_s:
            self._request(now)
        return None

    def _request(self, now: float) -> None:
        assert self._target is not None
        # the yaw limits first (companion.run.turnsetup takes their answers): ArduPilot
        # answers in order, so they are in by the time the setup is decided
        for name in self.also_request:
            self.send(param_request_read_message(*self._target, name))
        for name in SETUP_PARAMS:
            if name not in self.values:
                self.send(param_request_read_message(*self._target, name))
        self._next_send_s = now + self.resend_s

    def choice(self, guidance: GuidanceParams, auto: FromAutopilot) -> Setup:
        """The decision from the evidence gathered, for other guidance keys (a ground station
        set SEL_VEL_SP or SEL_CRAB_SRC, to `auto` or to a value, after the start)."""
        return decide(
            guidance,
            auto,
            self.values,
            ardupilot=self._ardupilot,
            answered=self._answered,
            wait_s=self.wait_s,
        )

    def guidance_for(self, guidance: GuidanceParams, auto: FromAutopilot) -> GuidanceParams:
        """`guidance` with its `auto` keys as the setup decides them; unchanged until the
        setup is made (the companion does not engage before)."""
        if self.result is None:
            return guidance
        choice = self.choice(guidance, auto)
        return replace(
            guidance, velocity_setpoint=choice.velocity_setpoint, crab_source=choice.crab_source
        )

    def _decide(self) -> Setup:
        self.result = self.choice(self.guidance, self.auto)
        return self.result
