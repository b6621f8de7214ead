"""MAVLink 2 signing: frames refused for a missing or wrong signature change nothing and are
counted, by the bridge (summary line, /bridge/stats) and by the companion (its link, its
summary line and /companion/stats), over real UDP."""

from __future__ import annotations

import select
import socket
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.logs.reader import read_log
from companion.mavlink.enums import MAV_CMD_DO_SET_MODE, MAV_CMD_REQUEST_MESSAGE, SubMode
from companion.mavlink.link import Link
from companion.run.runlog import RunStats
from companion.typed_yaml import signing_key_from_text
from sim_bridge.lab.demo import ROOT, START_TIMEOUT_S, Proc, bridge_command, bridge_ready
from sim_bridge.mavlink.serve import SIGNING_EPOCH_S, SIGNING_UNITS_PER_S

KEY_TEXT = "a test passphrase"
KEY = signing_key_from_text(KEY_TEXT)
OTHER_KEY = signing_key_from_text("not the key")


def codec(key: bytes | None, sysid: int = 255, compid: int = 190) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = round((time.time() - SIGNING_EPOCH_S) * SIGNING_UNITS_PER_S)
    return mav


def set_mode(mode: int) -> mavlink.MAVLink_message:
    return mavlink.MAVLink_command_long_message(
        1, 1, MAV_CMD_DO_SET_MODE, 0, 1, mode, 0, 0, 0, 0, 0
    )


class Gcs:
    """A raw ground station socket: sends frames as given, reads everything it gets."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.to = ("127.0.0.1", port)
        self.parser = mavlink.MAVLink(None)  # no key: reads the bridge's signed frames

    def send(self, mav: mavlink.MAVLink, msg: mavlink.MAVLink_message) -> None:
        self.sock.sendto(msg.pack(mav), self.to)

    def wait_for(self, match, timeout_s: float = 20.0) -> list:
        """Every message read until one matches (that one last); drains as it waits."""
        seen: list = []
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.sock], [], [], 0.1)
            if not ready:
                continue
            data = self.sock.recv(65535)
            for msg in self.parser.parse_buffer(data) or []:
                seen.append(msg)
                if match(msg):
                    return seen
        raise AssertionError(f"nothing matched within {timeout_s} s; got {len(seen)} messages")


@pytest.mark.integration
def test_the_bridge_refuses_unsigned_and_wrongly_signed_commands_and_counts_them(tmp_path):
    # GIVEN a bridge with a signing key (boots in MANUAL) and a ground station that has it
    log = tmp_path / "bridge.mcap"
    proc = Proc("bridge", bridge_command(
        "serve", str(ROOT / "missions" / "paper.yaml"), "--link", "udpin:127.0.0.1:0",
        "--signing-key", KEY_TEXT, "--log", str(log),
    ), tmp_path / "bridge.log")  # fmt: skip
    try:
        ports = bridge_ready(proc, START_TIMEOUT_S)
        assert ports is not None, proc.last_error()
        gcs = Gcs(ports[0])
        good, wrong, unsigned = codec(KEY), codec(OTHER_KEY), codec(None)
        gcs.send(good, mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        gcs.wait_for(lambda m: m.get_type() == "HEARTBEAT")
        # WHEN STABILIZE is asked for with another key's signature and with none (3 each)
        for _ in range(3):
            gcs.send(wrong, set_mode(SubMode.STABILIZE))
            gcs.send(unsigned, set_mode(SubMode.STABILIZE))
        # ... and then a correctly signed command, whose ACK says all before it was read
        probe = mavlink.MAVLink_command_long_message(
            1, 1, MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 0, 0, 0, 0, 0
        )
        gcs.send(good, probe)
        seen = gcs.wait_for(
            lambda m: m.get_type() == "COMMAND_ACK" and m.command == MAV_CMD_REQUEST_MESSAGE
        )
        # THEN the refused commands got no answer and the mode did not change
        assert not [m for m in seen if m.get_type() == "COMMAND_ACK" and m.command == 176]
        beat = gcs.wait_for(lambda m: m.get_type() == "HEARTBEAT")[-1]
        assert beat.custom_mode == SubMode.MANUAL
        # ... while the same command correctly signed is obeyed (the check can fail)
        gcs.send(good, set_mode(SubMode.STABILIZE))
        acks = gcs.wait_for(lambda m: m.get_type() == "COMMAND_ACK" and m.command == 176)
        assert acks[-1].result == 0
        beat = gcs.wait_for(
            lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == SubMode.STABILIZE
        )[-1]
        gcs.sock.close()
    finally:
        assert proc.stop() == 0, proc.last_error()
    # ... and the bridge reports exactly the six refused frames, in its summary and its log
    summary = proc.queued_lines()[-1]
    assert summary.endswith(
        "0 bad frames ignored, 6 frames refused by signing (3 unsigned, 3 bad signature, "
        "0 replayed)"
    ), summary
    stats = read_log(log).topic("/bridge/stats")[-1][1]
    assert stats["signing_refused"] == {"unsigned": 3, "bad_signature": 3, "replayed": 0}
    (link_counters,) = stats["links"].values()
    assert (link_counters["unsigned"], link_counters["bad_signature"]) == (3, 3)


def test_the_companion_link_refuses_and_counts_unsigned_and_wrongly_signed_frames() -> None:
    # GIVEN the companion's link with a signing key, listening on a loopback port
    link = Link("udpin:127.0.0.1:0", source_system=1, source_component=191, signing_key=KEY)
    assert link.local_address is not None
    port = link.local_address[1]
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        beat = mavlink.MAVLink_heartbeat_message(12, 3, 0, 19, 3, 3)
        # WHEN an autopilot heartbeat comes unsigned, with another key (2 each), then signed
        vehicle_wrong, vehicle_plain = codec(OTHER_KEY, 1, 1), codec(None, 1, 1)
        for mav in (vehicle_plain, vehicle_wrong, vehicle_plain, vehicle_wrong):
            sender.sendto(beat.pack(mav), ("127.0.0.1", port))
        sender.sendto(beat.pack(codec(KEY, 1, 1)), ("127.0.0.1", port))
        got = []
        deadline = time.monotonic() + 10.0
        while not got and time.monotonic() < deadline:
            got += [m for m, _ in link.poll(0.1)]
        # THEN only the signed one reaches the companion, and the others are counted apart
        assert [m.get_type() for m in got] == ["HEARTBEAT"]
        assert (link.unsigned_frames, link.bad_signature_frames, link.bad_frames) == (2, 2, 0)
        assert link.refused_frames == 4
    finally:
        sender.close()
        link.close()


def test_a_forged_frame_from_the_future_does_not_lock_the_autopilot_out() -> None:
    # GIVEN the companion's link with a signing key, and the genuine autopilot's stream
    link = Link("udpin:127.0.0.1:0", source_system=1, source_component=191, signing_key=KEY)
    assert link.local_address is not None
    port = link.local_address[1]
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    genuine = codec(KEY, 1, 1)
    forger = codec(OTHER_KEY, 1, 1)
    hour = 3600 * SIGNING_UNITS_PER_S
    forger.signing.timestamp = genuine.signing.timestamp + hour  # same stream, an hour ahead
    beat = mavlink.MAVLink_heartbeat_message(12, 3, 0, 19, 3, 3)

    def received(n_frames: int) -> list[str]:
        """What reaches the companion of the next `n_frames` frames (accepted or refused)."""
        got: list[str] = []
        refused_before = link.refused_frames
        deadline = time.monotonic() + 5.0
        while link.refused_frames - refused_before + len(got) < n_frames:
            assert time.monotonic() < deadline, "a frame sent over loopback did not arrive"
            got += [m.get_type() for m, _ in link.poll(0.05)]
        return got

    try:
        # WHEN a frame with the wrong key and a timestamp an hour ahead comes first
        sender.sendto(beat.pack(forger), ("127.0.0.1", port))
        first = beat.pack(genuine)
        sender.sendto(first, ("127.0.0.1", port))
        # THEN the genuine frame behind it is accepted (pymavlink's own check would have
        # recorded the forged timestamp and refused it as a replay)
        assert received(2) == ["HEARTBEAT"]
        assert link.bad_signature_frames == 1
        # ... the companion's own signing clock did not jump to the forger's hour
        assert link._conn.mav.signing.timestamp < forger.signing.timestamp
        # WHEN the genuine frame is replayed, then the autopilot sends its next one
        sender.sendto(first, ("127.0.0.1", port))
        sender.sendto(beat.pack(genuine), ("127.0.0.1", port))
        # THEN the replay is refused and the next genuine frame is accepted
        assert received(2) == ["HEARTBEAT"]
        assert (link.bad_signature_frames, link.unsigned_frames) == (2, 0)
    finally:
        sender.close()
        link.close()


def test_the_companion_summary_reports_refused_frames_only_when_signing() -> None:
    signed = RunStats(setpoints=7, signed=True, unsigned_frames=2, bad_signature_frames=3)
    assert (
        signed.summary() == "7 setpoints; signing: 5 frames refused (2 unsigned, 3 bad signature)"
    )
    assert RunStats(setpoints=7).summary() == "7 setpoints"


@pytest.mark.parametrize(
    ("vehicle_key", "said"),
    [
        (OTHER_KEY, "frames signed with another key refused: is --signing-key the autopilot's?"),
        (None, "unsigned frames refused: is signing set up on the autopilot?"),
    ],
)
def test_a_companion_that_hears_only_refused_frames_says_why_in_one_line(
    vehicle_key: bytes | None, said: str
) -> None:
    # GIVEN an autopilot on a loopback socket that heart-beats signed with another key (or
    # unsigned) to whoever writes to it, and a companion with the key
    import subprocess
    import sys

    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    port = vehicle.getsockname()[1]
    mav = codec(vehicle_key, 1, 1)
    beat = mavlink.MAVLink_heartbeat_message(12, 3, 0, 19, 3, 3)
    cmd = [sys.executable, "-m", "companion.cli", "run", "--connect", f"udpout:127.0.0.1:{port}",
           "--signing-key", KEY_TEXT, "--connect-timeout", "2"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60.0  # against a hang
        while proc.poll() is None and time.monotonic() < deadline:
            ready, _, _ = select.select([vehicle], [], [], 0.1)
            if ready:  # the companion's heartbeat: answer where it came from
                _, peer = vehicle.recvfrom(4096)
                vehicle.sendto(beat.pack(mav), peer)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        vehicle.close()
    # THEN it exits 1 with one line that says why, not "is the URL right?"
    lines = err.strip().splitlines()
    assert proc.returncode == 1 and len(lines) == 1, err
    assert lines[0].startswith(
        f"selos-companion: error: no autopilot heartbeat on udpout:127.0.0.1:{port} within 2 s ("
    )
    assert said in lines[0] and "Traceback" not in err
