"""Fault drills against ArduPilot's real ArduSub SITL (docs/FAULT_DRILLS.md).

Each drill flies the lawnmower (`sitl_missions.lawnmower`: 4 lanes of 40 m, 10 m apart) with
`selos-companion run --engage` from the hold start (`sitl_start`), puts one fault in
mid-leg, and measures from the firmware's own telemetry on the ground station's link (TCP
5760: HEARTBEAT's mode and arming, LOCAL_POSITION_NED, MISSION_CURRENT, STATUSTEXT) and from
the companion's MCAP logs (`/companion/setpoint`, `/companion/event`) what happened and
when, on the vehicle clock (`time_boot_ms`, which the companion's log times are too).

| drill | the fault |
|---|---|
| `takeover` | the ground station: MANUAL, GUIDED again, POSHOLD, GUIDED again; then the |
| | joystick in GUIDED (MANUAL_CONTROL, yaw stick for 3 s) |
| `kill` | the companion SIGKILLed mid-leg, started again with the same command line |
| `link` | the companion's TCP link through a relay (`Relay`) that discards every byte, both |
| | ways, for 10 s and then 60 s of vehicle time (the connections stay open) |
| `signing` | SETUP_SIGNING before arming; the companion signs; an unsigned sender on TCP 5763 |
| | streams setpoints; a companion with another key |
| `restart` | the SITL SIGKILLed mid-leg, started again on its eeprom (parameters, mission) |
| `gps` | vectored: SIM_GPS1_ENABLE 0 mid-leg (FS_EKF_ACTION 2) until the EKF failsafe |
| | disarms, then 1; GUIDED and arming by the ground station |

One drill: `python -m sim_bridge.lab.sitl_drills run --drill takeover --out DIR` (in a new
network namespace, as `sitl_ardusub`); `DIR/result.json` holds what was measured
(`measured`), the checks and whether each held (`checks`), and notes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Final

from sim_bridge.lab.sitl_ardusub import ENV_SITL, in_netns, in_own_netns
from sim_bridge.lab.sitl_gcs import MODE_GUIDED, SitlError
from sim_bridge.lab.sitl_rig import (
    COMPANION_PORT,
    CYCLE_S,
    KEY_HEX,
    MODE_MANUAL,
    MODE_POSHOLD,
    SECOND_PORT,
    SIGNING_EPOCH_S,
    STILL_M_S,
    WP_LINE,
    WRONG_KEY_HEX,
    DrillResult,
    DrillSpec,
    DrillStation,
    Relay,
    Rig,
    events,
    finish,
    first_event,
    heading_wp,
    setpoint_times,
    speed_below_after,
)
from sim_bridge.lab.sitl_start import prepare

MODULE: Final = "sim_bridge.lab.sitl_drills"
#: How long the GPS drill keeps SITL's GPS off, unless the EKF failsafe acts first (s).
GPS_OFF_S: Final = 60.0
DRILLS: Final = ("takeover", "kill", "link", "signing", "restart", "gps")


# --- the drills ------------------------------------------------------------------------------


def _mode_change(rig: Rig, mode: int, name: str, result: DrillResult) -> None:
    """Takeover to `mode` for 5 s, back to GUIDED; measured into `result` under `name`."""
    gcs, companion = rig.gcs, rig.companions[-1]
    assert gcs is not None
    said = [line for line in companion.lines() if "info: waypoint " in line]
    leg = heading_wp(said[-1]) if said else None
    t_ack = gcs.set_mode(mode, 30.0)
    t_seen = next(t for t, m, _ in reversed(gcs.modes) if m == mode)
    rig.wait_s(5.0)
    guided_between = any(m == MODE_GUIDED for t, m, _ in gcs.modes if t > t_seen)
    t_back = gcs.set_mode(MODE_GUIDED, 30.0)
    t_resumed = rig.wait_line_after(companion, "resumed towards waypoint", t_back, 60.0)
    rig.wait_s(5.0)
    logs = rig.logs()
    sp = rig.read(setpoint_times, logs)
    evs = rig.read(events, logs)
    t_told = first_event(evs, "pilot has control", t_ack - 1.0)
    after = [t for t in sp if t_seen < t < t_back]
    resumed_line = next(e for t, e in evs if t >= t_back and "resumed towards" in e)
    first_sp = next((t for t in sp if t > t_back), None)
    m = result.measured
    m[f"{name}: mode seen (s)"] = round(t_seen, 2)
    m[f"{name}: companion stopped after (s)"] = None if t_told is None else round(t_told - t_ack, 2)
    m[f"{name}: setpoints after the mode was seen"] = len(after)
    m[f"{name}: GUIDED again to resumed (s)"] = round(t_resumed - t_back, 2)
    m[f"{name}: GUIDED again to first setpoint (s)"] = (
        None if first_sp is None else round(first_sp - t_back, 2)
    )
    m[f"{name}: leg before, resumed towards"] = f"{leg}, {heading_wp(resumed_line)}"
    c = result.checks
    c[f"{name}: at most one setpoint after the mode change"] = len(after) <= 1
    c[f"{name}: the operator told (STATUSTEXT at the ground station)"] = any(
        "pilot has control" in text for t, text in gcs.texts if t >= t_ack - 1.0
    )
    c[f"{name}: GUIDED never taken back by the companion"] = not guided_between
    c[f"{name}: resumed the leg it was on"] = leg is not None and heading_wp(resumed_line) == leg


def drill_takeover(rig: Rig) -> DrillResult:
    result = rig.result
    rig.hold_and_upload()
    companion = rig.start_companion(rig.companion_cmd(f"tcp:127.0.0.1:{COMPANION_PORT}"))
    rig.wait_line(companion, WP_LINE.format(3), 300.0)
    rig.wait_s(5.0)  # on the lane back, towards waypoint 3
    _mode_change(rig, MODE_MANUAL, "MANUAL", result)
    _mode_change(rig, MODE_POSHOLD, "POSHOLD", result)
    _joystick(rig, result)
    return finish(rig, result)


def _joystick(rig: Rig, result: DrillResult) -> None:
    """MANUAL_CONTROL in GUIDED: yaw stick right for 3 s of vehicle time at 10 Hz."""
    gcs = rig.gcs
    assert gcs is not None
    t0 = gcs.t_s
    yaw0 = gcs.yaw_rad or 0.0
    while gcs.t_s < t0 + 3.0:
        gcs.conn.mav.manual_control_send(1, 0, 0, 500, 600, 0)  # x, y, z (neutral), r
        gcs.pump(0.1 / rig.spec.speedup)
    t1 = gcs.t_s
    rig.wait_s(5.0)
    sp = rig.read(setpoint_times, rig.logs())
    during = [t for t in sp if t0 <= t <= t1]
    turned = [abs(math.remainder(y - yaw0, math.tau)) for t, y in gcs.yaws if t0 <= t <= t1]
    m = result.measured
    m["joystick: setpoints during 3 s of yaw stick"] = len(during)
    m["joystick: heading turned by (deg)"] = round(math.degrees(max(turned, default=0.0)), 1)
    m["joystick: mode during"] = str({mo for t, mo, _ in gcs.modes if t0 <= t <= t1} or "GUIDED")
    result.checks["joystick: still GUIDED"] = all(
        mo == MODE_GUIDED for t, mo, _ in gcs.modes if t0 <= t <= t1 + 5.0
    )


def drill_kill(rig: Rig) -> DrillResult:
    result = rig.result
    rig.hold_and_upload()
    cmd = rig.companion_cmd(f"tcp:127.0.0.1:{COMPANION_PORT}")
    first = rig.start_companion(cmd)
    rig.wait_line(first, WP_LINE.format(3), 300.0)
    rig.wait_s(8.0)  # mid-lane, back towards waypoint 3
    gcs = rig.gcs
    assert gcs is not None
    seq_before = gcs.current_seq[-1][1] if gcs.current_seq else None
    first.proc.kill()  # SIGKILL, our own child
    t_kill = gcs.t_s
    first.proc.wait(30.0)
    rig.wait_s(10.0)
    t_still = speed_below_after(gcs.speeds, t_kill, STILL_M_S)
    mode_after = gcs.mode_at(gcs.t_s)
    t_start = gcs.t_s
    second = rig.start_companion(cmd)
    t_engaged = rig.wait_line(second, "resumed towards", 120.0)
    rig.wait_s(5.0)
    evs = rig.read(events, rig.logs())
    said = [e for t, e in evs if t >= t_start and e.startswith(("waypoint ", "resumed "))]
    toward = next((heading_wp(e) for e in said if heading_wp(e) is not None), None)
    sp = rig.read(setpoint_times, rig.logs())
    first_sp = next((t for t in sp if t > t_start), None)
    m = result.measured
    m["killed at (s)"] = round(t_kill, 2)
    m["MISSION_CURRENT seq at the kill"] = seq_before
    m["kill to still (< 0.15 m/s) (s)"] = None if t_still is None else round(t_still - t_kill, 2)
    m["mode 10 s after the kill"] = str(mode_after)
    m["restart to engaged (s)"] = round(t_engaged - t_start, 2)
    m["restart to first setpoint (s)"] = None if first_sp is None else round(first_sp - t_start, 2)
    m["restarted companion heads for waypoint"] = toward
    rig.wait_line(second, WP_LINE.format(4), 200.0)
    c = result.checks
    c["the firmware held the vehicle (still within 10 s)"] = t_still is not None
    c["still GUIDED and armed"] = mode_after == (MODE_GUIDED, True)
    c["resumed towards waypoint 3, not 1"] = toward == 3
    return finish(rig, result)


def _outage(rig: Rig, relay: Relay, seconds: float, result: DrillResult) -> None:
    """The link silent for `seconds` of vehicle time; measured into `result`."""
    gcs, companion = rig.gcs, rig.companions[-1]
    assert gcs is not None
    name = f"{seconds:g} s"
    dropped0 = relay.setpoints_dropped
    t0 = gcs.t_s
    relay.blackhole.set()
    rig.wait_s(seconds)
    relay.blackhole.clear()
    t1 = gcs.t_s
    t_resumed = rig.wait_line_after(companion, "resumed towards", t1, 120.0)
    rig.wait_s(5.0)
    logs = rig.logs()
    sp = rig.read(setpoint_times, logs)
    t_still = speed_below_after(gcs.speeds, t0, STILL_M_S)
    silent = [t for t in sp if t0 + 0.5 < t < t1]
    first_after = next((t for t in sp if t > t0 + 0.5), None)
    m = result.measured
    m[f"{name}: setpoints sent into the silence (relay)"] = relay.setpoints_dropped - dropped0
    m[f"{name}: link cut to still (< 0.15 m/s) (s)"] = (
        None if t_still is None else round(t_still - t0, 2)
    )
    m[f"{name}: link back to resumed (s)"] = round(t_resumed - t1, 2)
    m[f"{name}: link back to first setpoint (s)"] = (
        None if first_after is None else round(first_after - t1, 2)
    )
    m[f"{name}: mode during"] = str(sorted({mo for t, mo, _ in gcs.modes if t0 <= t <= t1}))
    c = result.checks
    c[f"{name}: at most one setpoint into the silence"] = relay.setpoints_dropped - dropped0 <= 1
    c[f"{name}: no setpoint logged from a stale sample"] = not silent and (
        first_after is not None and first_after >= t1 - CYCLE_S
    )
    c[f"{name}: the firmware held the vehicle"] = t_still is not None and t_still < t1
    c[f"{name}: GUIDED and armed throughout"] = gcs.mode_at(t1) == (MODE_GUIDED, True) and all(
        mo == MODE_GUIDED and armed for t, mo, armed in gcs.modes if t0 <= t <= t1
    )


def drill_link(rig: Rig) -> DrillResult:
    result = rig.result
    rig.hold_and_upload()
    relay = Relay(COMPANION_PORT)
    relay.start()
    try:
        companion = rig.start_companion(rig.companion_cmd(f"tcp:127.0.0.1:{relay.port}"))
        rig.wait_line(companion, WP_LINE.format(3), 300.0)
        rig.wait_s(3.0)
        _outage(rig, relay, 10.0, result)
        _outage(rig, relay, 60.0, result)
        result.measured["setpoints passed by the relay"] = relay.setpoints_passed
    finally:
        relay.stop.set()
        relay.join(5.0)
    return finish(rig, result)


def _setup_signing(gcs: DrillStation) -> None:
    """SETUP_SIGNING on the ground station's link (ArduSub takes it only disarmed)."""
    stamp = int((time.time() - SIGNING_EPOCH_S) * 1e5)
    gcs.conn.mav.setup_signing_send(1, 1, bytes.fromhex(KEY_HEX), stamp)
    gcs.pump(1.0)


def _push_east(rig: Rig, conn: Any, seconds: float) -> tuple[float, float]:
    """`conn` streams a 1 m/s eastward velocity setpoint at 10 Hz for `seconds` of vehicle
    time; how far east of the lane the vehicle then went (max over the push and 2 s after),
    and heartbeats `conn` received (its link is alive)."""
    gcs = rig.gcs
    assert gcs is not None
    t0 = gcs.t_s
    east0 = gcs.east_m[-1][1]
    beats = 0
    while gcs.t_s < t0 + seconds:
        conn.mav.set_position_target_local_ned_send(
            0, 1, 1, 1, 0b1101_1100_0111, 0, 0, 0, 0.0, 1.0, 0.0, 0, 0, 0, 0, 0
        )
        gcs.pump(0.1 / rig.spec.speedup)
        while (msg := conn.recv_match(blocking=False)) is not None:
            beats += msg.get_type() == "HEARTBEAT"
    rig.wait_s(2.0)
    east = max(abs(e - east0) for t, e in gcs.east_m if t >= t0)
    return east, float(beats)


def drill_signing(rig: Rig) -> DrillResult:
    from pymavlink import mavutil

    result = rig.result
    rig.hold_and_upload(before_arming=_setup_signing)
    signed = ["--signing-key", KEY_HEX]
    companion = rig.start_companion(rig.companion_cmd(f"tcp:127.0.0.1:{COMPANION_PORT}", signed))
    rig.wait_line(companion, WP_LINE.format(3), 300.0)
    rig.wait_s(5.0)
    gcs = rig.gcs
    assert gcs is not None
    second = mavutil.mavlink_connection(
        f"tcp:127.0.0.1:{SECOND_PORT}", source_system=254, source_component=191
    )
    try:
        refused_m, beats = _push_east(rig, second, 5.0)
    finally:
        second.close()
    rig.wait_s(2.0)
    # the same push on the ground station's own link: channel 0, which ArduPilot always
    # takes unsigned (GCS_Signing.cpp: accept_unsigned_callback)
    accepted_m, _ = _push_east(rig, gcs.conn, 5.0)
    rig.wait_line_after(companion, "waypoint", gcs.t_s, 120.0)
    wrong = rig.start_companion(
        rig.companion_cmd(
            f"tcp:127.0.0.1:{SECOND_PORT}",
            ["--signing-key", WRONG_KEY_HEX, "--connect-timeout", "10"],
        )
    )
    deadline = time.monotonic() + 60.0  # against a hang; pumping, or the GCS failsafe acts
    while wrong.proc.poll() is None and time.monotonic() < deadline:
        gcs.pump(0.2)
    if wrong.proc.poll() is None:
        wrong.proc.kill()
        wrong.proc.wait()
    wrong.reader.join(10.0)
    told = [line for line in wrong.lines() if "signing" in line or "key" in line]
    m = result.measured
    m["unsigned sender on 5763: heartbeats it received"] = int(beats)
    m["unsigned sender on 5763: vehicle pushed east (m)"] = round(refused_m, 2)
    m["the same push on channel 0 (5760): pushed east (m)"] = round(accepted_m, 2)
    m["companion with another key: exit"] = wrong.proc.returncode
    m["companion with another key: said"] = told[-1] if told else None
    c = result.checks
    c["the signed companion followed (waypoint 3 and on)"] = (
        companion.find("info: waypoint 3/") is not None
    )
    c["the unsigned sender's link was alive"] = beats >= 2
    c["the unsigned sender's setpoints were refused (< 0.5 m east)"] = refused_m < 0.5
    c["the push is seen when accepted (channel 0, > 1 m east)"] = accepted_m > 1.0
    c["another key: exit 1 and one line saying so"] = wrong.proc.returncode == 1 and len(told) == 1
    return finish(rig, result)


def drill_restart(rig: Rig) -> DrillResult:
    """The SITL SIGKILLed mid-leg and started again on its eeprom (parameters, mission):
    the companion (`--engage`: GUIDED and arming once per autopilot boot) waits, reconnects
    and engages again. Times after the restart are in the new boot's clock (the
    companion's continues across it: its own differences are vehicle seconds too)."""
    result = rig.result
    rig.hold_and_upload()
    companion = rig.start_companion(rig.companion_cmd(f"tcp:127.0.0.1:{COMPANION_PORT}"))
    rig.wait_line(companion, WP_LINE.format(3), 300.0)
    rig.wait_s(5.0)
    before = rig.gcs
    assert before is not None
    t_kill = before.t_s
    rig.kill_sitl()
    time.sleep(2.0)  # dead for a moment, as a reboot is
    rig.start_sitl(wipe=False)
    gcs = rig.connect()
    gcs.pump(1.0)
    prepare(gcs, rig.run_spec, rig.out)  # the ground station's streams again
    t_boot_pos = gcs.t_s
    t_resumed_c = rig.wait_line_after(companion, "resumed towards", 0.0, 300.0)
    t_restart_c = companion.find("autopilot restarted")
    guided = [t for t, mo, armed in gcs.modes if mo == MODE_GUIDED and armed]
    rig.wait_line_after(companion, WP_LINE.format(4), t_resumed_c, 200.0)
    evs = rig.read(events, rig.logs())
    resumed = next(e for t, e in evs if t >= t_resumed_c - CYCLE_S and "resumed towards" in e)
    m = result.measured
    m["killed at (s, first boot)"] = round(t_kill, 2)
    m["modes after the restart (s, mode, armed)"] = str(gcs.modes[:4])
    m["new boot: position telemetry at (s)"] = round(t_boot_pos, 2)
    m["new boot: GUIDED and armed at (s)"] = round(guided[0], 2) if guided else None
    m["companion: restart seen to resumed (s)"] = (
        None if t_restart_c is None else round(t_resumed_c - t_restart_c, 2)
    )
    m["companion: resumed towards"] = heading_wp(resumed)
    c = result.checks
    c["the companion saw the restart"] = t_restart_c is not None
    c["resumed towards waypoint 3"] = heading_wp(resumed) == 3
    c["engaged again (GUIDED and armed on the new boot)"] = bool(guided)
    c["the companion kept running"] = companion.proc.poll() is None
    return finish(rig, result)


def drill_gps(rig: Rig) -> DrillResult:
    """Vectored: SIM_GPS1_ENABLE 0 mid-leg with FS_EKF_ACTION 2 (disarm) for `GPS_OFF_S`
    of vehicle time or until the EKF failsafe disarms, then 1. ArduSub stops sending
    LOCAL_POSITION_NED once its EKF has no position, so the companion's samples stop: it
    says the telemetry is stale and sends nothing. With the position back, the ground
    station asks for GUIDED and arms if the failsafe disarmed (the companion, having engaged
    on this boot, does not)."""
    result = rig.result
    rig.hold_and_upload()
    gcs = rig.gcs
    assert gcs is not None
    gcs.set_param("FS_EKF_ACTION", 2.0)
    companion = rig.start_companion(rig.companion_cmd(f"tcp:127.0.0.1:{COMPANION_PORT}"))
    rig.wait_line(companion, WP_LINE.format(3), 300.0)
    rig.wait_s(5.0)
    t_fault = gcs.t_s
    gcs.set_param("SIM_GPS1_ENABLE", 0.0)
    deadline = time.monotonic() + GPS_OFF_S / rig.spec.speedup * 3 + 60.0  # against a hang
    t_no_pos: float | None = None
    while gcs.armed and gcs.t_s < t_fault + GPS_OFF_S and time.monotonic() < deadline:
        gcs.pump(0.1)
        if t_no_pos is None and not gcs.position_ok():
            t_no_pos = gcs.t_s
    t_disarmed = None if gcs.armed else gcs.t_s
    t_gps_on = gcs.t_s
    gcs.set_param("SIM_GPS1_ENABLE", 1.0)
    gcs.wait("the EKF's position again", gcs.position_ok, 300.0 / rig.spec.speedup + 60.0)
    t_pos_back = gcs.t_s
    if t_disarmed is not None:
        gcs.set_mode(MODE_GUIDED, 60.0)
        gcs.arm(60.0)
    t_back = gcs.t_s
    t_resumed = rig.wait_line_after(companion, "resumed towards", t_gps_on, 120.0)
    rig.wait_s(5.0)
    logs = rig.logs()
    sp = rig.read(setpoint_times, logs)
    evs = rig.read(events, logs)
    said = ("EKF has no position", "telemetry stale", "pilot has control")
    stops = [t for t in (first_event(evs, text, t_fault) for text in said) if t is not None]
    t_stop = min(stops) if stops else None
    no_pos_sp = [t for t in sp if t_no_pos is not None and t_no_pos < t < t_gps_on]
    stopped_sp = [t for t in sp if t_stop is not None and t_stop < t < t_pos_back]
    resumed = next(e for t, e in evs if t >= t_resumed - CYCLE_S and "resumed towards" in e)
    texts = [f"{t:.1f} s: {x}" for t, x in gcs.texts if t >= t_fault and "EKF" in x]
    m = result.measured
    m["GPS off at (s)"] = round(t_fault, 2)
    m["GPS off to the EKF without a position (s)"] = (
        None if t_no_pos is None else round(t_no_pos - t_fault, 2)
    )
    m["GPS off to disarmed by the EKF failsafe (s)"] = (
        None if t_disarmed is None else round(t_disarmed - t_fault, 2)
    )
    m["GPS off to the companion's stop (s)"] = (
        None if t_stop is None else round(t_stop - t_fault, 2)
    )
    m["the companion's stop said"] = next((e for t, e in evs if t == t_stop), None)
    m["setpoints with the EKF without a position"] = len(no_pos_sp)
    m["GPS on to a position again (s)"] = round(t_pos_back - t_gps_on, 2)
    m["position again (and GUIDED, armed) to resumed (s)"] = round(t_resumed - t_back, 2)
    m["resumed towards"] = heading_wp(resumed)
    m["autopilot said"] = "; ".join(texts[:6])
    c = result.checks
    c["the EKF lost its position"] = t_no_pos is not None
    c["the companion stopped and said why"] = t_stop is not None
    c["no setpoint between the stop and the position back"] = not stopped_sp
    c["resumed towards waypoint 3"] = heading_wp(resumed) == 3
    return finish(rig, result)


def drill(spec: DrillSpec, out_dir: Path) -> DrillResult:
    out_dir.mkdir(parents=True, exist_ok=True)
    rig = Rig(spec, out_dir)
    try:
        rig.start_sitl()
        try:
            return DRILL_FUNCTIONS[spec.drill](rig)
        except SitlError as exc:  # what was measured up to here, and why it stopped
            rig.result.checks["the drill ran to its end"] = False
            rig.result.notes.append(f"stopped: {exc}")
            return finish(rig, rig.result) if rig.gcs is not None else rig.result
    finally:
        rig.close()


DRILL_FUNCTIONS: Final[dict[str, Callable[[Rig], DrillResult]]] = {
    "takeover": drill_takeover,
    "kill": drill_kill,
    "link": drill_link,
    "signing": drill_signing,
    "restart": drill_restart,
    "gps": drill_gps,
}


def run_isolated(spec: DrillSpec, out_dir: Path) -> DrillResult:
    """`drill` in its own network namespace; the result read back from `result.json`."""
    argv = ["run", "--sitl", spec.sitl, "--drill", spec.drill, "--model", spec.model]
    argv += ["--speedup", f"{spec.speedup:g}", "--current", f"{spec.current_m_s:g}"]
    argv += ["--out", str(out_dir)]
    rc = in_netns(MODULE, argv)
    result_file = out_dir / "result.json"
    if not result_file.exists():
        return DrillResult(spec.drill, spec.model, spec.speedup, notes=[f"exit {rc}"])
    data = json.loads(result_file.read_text())
    data.pop("passed", None)
    return DrillResult(**data)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=f"python -m {MODULE}", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    one = sub.add_parser("run", help="one drill (in a new network namespace)")
    one.add_argument("--drill", choices=DRILLS, required=True)
    one.add_argument("--model", choices=("vectored", "json"), default="vectored")
    one.add_argument("--speedup", type=float, default=1.0)
    one.add_argument("--current", type=float, default=0.0, help="m/s from the west")
    one.add_argument("--out", required=True)
    one.add_argument("--sitl", default=os.environ.get(ENV_SITL))
    args = parser.parse_args(argv)
    if not args.sitl or not Path(args.sitl).is_file():
        parser.error(f"--sitl (or {ENV_SITL}) must name the ardusub binary, got {args.sitl!r}")
    if args.drill == "gps" and args.model != "vectored":
        parser.error("--drill gps: SITL's GPS is the vectored model's (json: the physics')")
    if not in_own_netns():
        return in_netns(MODULE, sys.argv[1:] if argv is None else list(argv))
    out = Path(args.out).resolve()
    spec = DrillSpec(
        str(Path(args.sitl).resolve()), args.drill, args.model, args.speedup, args.current
    )
    try:
        result = drill(spec, out)
    except SitlError as exc:
        print(f"sitl_drills: {exc}", file=sys.stderr)
        return 1
    body = {
        "drill": result.drill, "model": result.model, "speedup": result.speedup,
        "measured": result.measured, "checks": result.checks, "notes": result.notes,
        "passed": result.passed,
    }  # fmt: skip
    (out / "result.json").write_text(json.dumps(body, indent=1) + "\n")
    print(json.dumps(body, indent=1))
    return 0 if result.passed else 1


if __name__ == "__main__":
    sys.exit(main())
