"""Link-delay compensation: how old a sample is when its setpoint takes effect, and the
sample moved forward by that much (docs/MODEL.md §12). Pure.

Over a slow radio the companion steers from where the vehicle *was*: a position sample
spends the downlink's delay reaching the companion, and the setpoint computed from it
spends the uplink's delay reaching the autopilot. Over 50 ms each way that costs the paper
mission about a tenth of its distance-to-path RMS (docs/MAVLINK.md "A bad radio").

`companion.run.linkdelay` measures that time on the autopilot's clock (TIMESYNC answered
right behind a setpoint: the lead is the answer's time less the sample's `time_boot_ms`),
and `predict` moves the sample forward by it: position by the ground velocity, heading by
the yaw rate (the vehicle does not change speed or turn rate appreciably in 0.1 s; beyond
`max_lead_s` nothing is extrapolated). The sample's time stays the measurement's, so the
filters that integrate over time see the vehicle clock unchanged.

| name | unit | clock |
|---|---|---|
| lead_s | s | a duration of the autopilot's clock (`time_boot_ms`) |
"""

from __future__ import annotations

from companion.core.angles import ssa
from companion.core.guidance import NavSample


def predict(sample: NavSample, yaw_rate_rad_s: float, lead_s: float) -> NavSample:
    """`sample` moved `lead_s` forward: position by its ground velocity, heading by the yaw
    rate; velocities, water speed and the sample's time unchanged."""
    if lead_s == 0.0:
        return sample
    return NavSample(
        t_s=sample.t_s,
        north_m=sample.north_m + sample.vel_north_m_s * lead_s,
        east_m=sample.east_m + sample.vel_east_m_s * lead_s,
        yaw_rad=ssa(sample.yaw_rad + yaw_rate_rad_s * lead_s),
        vel_north_m_s=sample.vel_north_m_s,
        vel_east_m_s=sample.vel_east_m_s,
        water_speed_m_s=sample.water_speed_m_s,
    )
