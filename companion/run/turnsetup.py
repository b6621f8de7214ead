"""The yaw-sized guidance keys left `auto`: from the autopilot's yaw limits and the turns.

`guidance.yaw_rate_max_rad_s`, `yaw_accel_max_rad_s2`, `corner_speed_m_s` and
`sideslip_turn_rate_rad_s` are `auto` unless the configuration gives them (a number, or
null for none). Then (docs/MODEL.md §13.8, companion/core/turning.py):

1. ArduSub's ATC_RATE_Y_MAX and ATC_ACCEL_Y_MAX, asked for at start beside FRAME_CONFIG and
   ARSPD_TYPE (`companion.run.autosetup` sends the requests; the answers come here through
   the run loop) give r_max (at most GUIDED's 60 deg/s yaw slew) and alpha_max;
2. while steering, every sample's yaw rate and the heading last commanded go to a
   `YawIdentifier`; where the vehicle's own saturated turns are clearly slower than the
   parameters say, they win;
3. `derive_turning` sizes the four keys from what is used. Each time they change, the run
   loop gives the follower its new parameters (at once, as SEL_YAW_RATE does) and says the
   new values once, with where they came from.

An autopilot that answers no ATC_RATE_Y_MAX (not an ArduSub: the project's bridge, another
autopilot) gets none of this: the keys stay null and (A1)'s yaw time sizes the radius, as
before. Pure: the values and samples are arguments.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields, replace
from typing import Final

from companion.core.guidance_params import GuidanceParams
from companion.core.turning import (
    ATC_ACCEL_Y_MAX,
    ATC_RATE_Y_MAX,
    Turning,
    YawIdentifier,
    autopilot_yaw_limits,
    derive_turning,
    effective_limit,
)
from companion.run.autosetup import FRAME_CONFIG
from companion.settings import FromAutopilot

#: The autopilot parameters read for the yaw (requested at start, before the setup's own).
TURN_PARAMS: Final = (ATC_RATE_Y_MAX, ATC_ACCEL_Y_MAX)


class TurnSetup:
    """The four yaw-sized keys of one run (module docstring)."""

    def __init__(self, auto: FromAutopilot, *, r_min_m: float) -> None:
        self.auto_keys = auto.turning
        self.r_min_m = r_min_m
        self.values: dict[str, float] = {}
        self.is_sub = False
        self.identifier = YawIdentifier()
        self.turning = derive_turning(None, None, r_min_m=r_min_m)
        self.why = "no yaw limits answered"
        #: the keys were said (with the setup's line); only changes are said after it
        self.announced = False

    def reconfigure(self, auto: FromAutopilot, *, r_min_m: float) -> None:
        """A parameter changed which keys are `auto`, or R_min (the corner speed's)."""
        self.auto_keys = auto.turning
        if r_min_m != self.r_min_m:
            self.r_min_m = r_min_m
            self._update()

    def reads(self, name: str) -> bool:
        """Whether an autopilot parameter is one of this part's (the frame too)."""
        return name in TURN_PARAMS or name == FRAME_CONFIG

    def on_autopilot_param(self, name: str, value: float, *, frame_known: bool) -> str | None:
        """An autopilot PARAM_VALUE of `reads`; the line to say when the keys changed."""
        if name == FRAME_CONFIG:
            return self.on_frame()
        return self.on_param(name, value, frame_known=frame_known)

    def on_param(self, name: str, value: float, *, frame_known: bool) -> str | None:
        """An autopilot PARAM_VALUE; the line to say when the keys changed."""
        if name not in TURN_PARAMS:
            return None
        self.values[name] = value
        self.is_sub = frame_known or self.is_sub
        return self._update()

    def on_frame(self) -> str | None:
        """FRAME_CONFIG answered: an ArduSub, whose GUIDED slews its yaw target at 60 deg/s."""
        if self.is_sub:
            return None
        self.is_sub = True
        return self._update() if self.values else None

    def observe(
        self, t_s: float, yaw_rad: float, yaw_rate_rad_s: float, heading_cmd_rad: float | None
    ) -> str | None:
        """A sample while steering (`heading_cmd_rad`: the heading last commanded; None when
        not steering); the line to say when a turn changed the keys."""
        if not self.values or not self.identifier.observe(
            t_s, yaw_rad, yaw_rate_rad_s, heading_cmd_rad
        ):
            return None
        return self._update()

    def _update(self) -> str | None:
        rate, accel, why = autopilot_yaw_limits(self.values, is_sub=self.is_sub)
        ident = self.identifier
        used_rate = effective_limit(rate, ident.rate_rad_s)
        used_accel = effective_limit(accel, ident.accel_rad_s2)
        if used_rate != rate or used_accel != accel:
            why += f"; the vehicle's own turns ({ident.turns}) are slower"
        turning = derive_turning(used_rate, used_accel, r_min_m=self.r_min_m)
        if turning == self.turning:
            return None
        self.turning = turning
        self.why = why
        if not self.auto_keys or not self.announced:
            return None
        return self.line()

    def line(self) -> str:
        return f"yaw-sized keys: {self.turning.describe()} ({self.why})"

    def announce(self) -> str | None:
        """The setup is decided: the line that says the keys, once (None when none is
        `auto` or the autopilot has no yaw limits: nothing was derived)."""
        if self.announced:
            return None
        self.announced = True
        if not self.auto_keys or not self.values:
            return None
        return self.line()

    def apply(self, guidance: GuidanceParams) -> GuidanceParams:
        """`guidance` with its `auto` yaw-sized keys as derived: from the rate and
        acceleration derived here, or from the configuration's where it gives them (an
        explicit key wins, and what follows from it follows it)."""
        auto = self.auto_keys
        if not auto:
            return guidance
        rate = self.turning.yaw_rate_max_rad_s
        if "yaw_rate_max_rad_s" not in auto:
            rate = guidance.yaw_rate_max_rad_s
        accel = self.turning.yaw_accel_max_rad_s2
        if "yaw_accel_max_rad_s2" not in auto:
            accel = guidance.yaw_accel_max_rad_s2
        derived = derive_turning(rate, accel, r_min_m=self.r_min_m)
        return replace(guidance, **{key: getattr(derived, key) for key in auto})

    def in_use(self, guidance: GuidanceParams) -> Mapping[str, float | None]:
        """The four keys' values the guidance steers by (the SEL_AU_* parameters)."""
        steered = self.apply(guidance)
        return {f.name: getattr(steered, f.name) for f in fields(Turning)}
