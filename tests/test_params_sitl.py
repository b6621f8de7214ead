"""The companion's parameters behind ArduPilot's real ArduSub SITL: its MAVLink routing.

Opt-in (`SELOS_ARDUSUB_SITL` names an `ardusub` binary, docs/REAL_FIRMWARE.md "On a real
ArduSub SITL").
A ground station on the SITL's TCP 5760, the companion on 5762, as on a vehicle whose
companion computer hangs off a telemetry port: ArduSub routes requests addressed to
1/191 to the port it heard 1/191 on, handles and forwards a broadcast one (QGroundControl's
PARAM_REQUEST_LIST to every component), and forwards the companion's PARAM_VALUEs (no
target) back. The run is in its own network namespace (the
SITL binds every address): this file runs itself there (`--inside`) and prints what the
ground station saw as one JSON line.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import pytest

ENV_SITL = "SELOS_ARDUSUB_SITL"
SITL = os.environ.get(ENV_SITL)
ROOT = Path(__file__).resolve().parent.parent


def inside(sitl: str, out: Path) -> dict[str, Any]:
    """The run (module docstring), in the current namespace."""
    sys.path.insert(0, str(ROOT))
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    from sim_bridge.lab.demo import Proc, companion_command
    from sim_bridge.lab.sitl_ardusub import default_params_file

    cmd = [sitl, "--model", "vectored", "--defaults", str(default_params_file(sitl)),
           "--sim-address=127.0.0.1", "-I0", "-w"]  # fmt: skip
    with (out / "sitl.log").open("w") as log:
        proc = subprocess.Popen(cmd, cwd=out, stdout=log, stderr=subprocess.STDOUT)
    companion = None
    seen: dict[str, Any] = {"companion": [], "autopilot": [], "texts": []}
    try:
        deadline = time.monotonic() + 60.0
        while True:  # the SITL waits for its first client on 5760
            try:
                gcs = mavutil.mavlink_connection(
                    "tcp:127.0.0.1:5760", source_system=255, source_component=190
                )
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        companion = Proc(
            "companion",
            companion_command("run", "--connect", "tcp:127.0.0.1:5762",
                              "--params", str(out / "params.yaml")),
            out / "companion.log",
        )  # fmt: skip

        def pump(seconds: float, stop: Any = None) -> None:
            end = time.monotonic() + seconds
            next_beat = 0.0
            while time.monotonic() < end:
                if time.monotonic() >= next_beat:
                    gcs.mav.heartbeat_send(6, 8, 0, 0, 4)
                    next_beat = time.monotonic() + 1.0
                m = gcs.recv_match(blocking=True, timeout=0.1)
                if m is None:
                    continue
                source = (m.get_srcSystem(), m.get_srcComponent())
                if m.get_type() == "PARAM_VALUE":
                    who = "companion" if source == (1, 191) else "autopilot"
                    seen[who].append([m.param_id, m.param_value, m.param_count, m.param_index])
                elif m.get_type() == "STATUSTEXT" and source == (1, 191):
                    seen["texts"].append(m.text)
                if stop is not None and stop(m):
                    return

        # the companion's heartbeat, forwarded by the autopilot
        pump(60.0, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 191)
        pump(3.0)
        seen["companion"].clear()
        gcs.mav.param_request_list_send(1, 191)
        pump(5.0)
        seen["list"] = list(seen["companion"])
        seen["companion"].clear()
        seen["autopilot"].clear()
        gcs.mav.param_request_read_send(1, 1, b"WPNAV_SPEED_UP", -1)
        pump(3.0)
        seen["autopilot_read"] = list(seen["autopilot"])
        seen["companion_read"] = list(seen["companion"])
        seen["companion"].clear()
        gcs.mav.param_set_send(1, 191, b"SEL_SPEED", 0.7, 9)
        gcs.mav.param_set_send(1, 191, b"SEL_LEAD", 5.0, 9)  # refused: [0, 2] s
        pump(3.0)
        seen["sets"] = list(seen["companion"])
        seen["companion"].clear()
        seen["autopilot"].clear()
        gcs.mav.param_request_list_send(1, 0)  # QGroundControl's: every component's
        pump(5.0)
        seen["broadcast"] = [len(seen["companion"]), len(seen["autopilot"])]
    finally:
        if companion is not None:
            companion.stop()
        proc.kill()  # with -w it may wait for physics and ignore SIGTERM
        proc.wait()
    kept = out / "params.yaml"
    seen["params_file"] = kept.read_text() if kept.exists() else ""
    return seen


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.skipif(
    not SITL or not Path(SITL).is_file() or shutil.which("unshare") is None,
    reason=f"{ENV_SITL} does not name an ardusub binary (or no unshare)",
)
def test_ardusub_routes_the_companions_parameters(tmp_path: Path) -> None:
    assert SITL is not None
    done = subprocess.run(
        ["unshare", "-n", "sh", "-c", 'ip link set lo up && exec "$0" "$@"',
         sys.executable, __file__, "--inside", SITL, str(tmp_path)],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    seen = json.loads(done.stdout.strip().splitlines()[-1])
    listed = seen["list"]
    assert [index for _, _, _, index in listed] == list(range(18))
    assert {count for _, _, count, _ in listed} == {18}
    ours, theirs = seen["broadcast"]
    assert ours == 18 and theirs > 100  # both answer a broadcast, each with its own
    sets = {name: value for name, value, _, _ in seen["sets"]}
    assert sets["SEL_SPEED"] == pytest.approx(0.7) and sets["SEL_LEAD"] == 1.0  # kept
    assert "max_lead_s must be in [0, 2] s" in "".join(seen["texts"])  # chunks, in order
    # a read addressed to the autopilot is the autopilot's: answered by it, not by us
    assert [name for name, *_ in seen["autopilot_read"]] == ["WPNAV_SPEED_UP"]
    assert seen["companion_read"] == []
    assert "speed_m_s: 0.7" in seen["params_file"]


if __name__ == "__main__" and len(sys.argv) == 4 and sys.argv[1] == "--inside":
    out_dir = Path(sys.argv[3]) if sys.argv[3] else Path(tempfile.mkdtemp())
    print(json.dumps(inside(sys.argv[2], out_dir)), flush=True)
