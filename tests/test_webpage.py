"""The operator's page (`companion.run.webpage`, `companion.run.pagestate`): its server over
real loopback sockets, BlueOS's service record, the state document against the run loop
that built it, and requests that are wrong, too big or too slow.

The run loop here is the real one (`Runner`) against the bridge's simulated ArduSub in
process (`VehicleCore` behind `LoopbackLink`, as tests/test_companion_runner.py), on a
clock the test advances; the server is the real `PageServer` on a port the system picks.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import socket
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from companion import __version__
from companion import cli as companion_cli
from companion.core.guidance import NavSample
from companion.run import webpage
from companion.run.engage import Phase
from companion.run.pagestate import MAX_TRACK_POINTS, TRACK_STEP_S, PageFeed
from companion.run.params import PARAMS
from companion.run.runner import Runner
from companion.run.webpage import MAX_CONNECTIONS, PageServer, register_service
from companion.settings import CompanionConfig, parse_http_address
from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.mavlink.ardusub_state import VehicleOptions
from sim_bridge.mavlink.loopback import LoopbackLink
from sim_bridge.sim.scenario import load_scenario
from tests.test_companion_runner import PAPER_NE, Clock, make_mission

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    tomllib = None

ROOT = Path(__file__).resolve().parent.parent
STEP_S = 0.05
#: Deadline of every socket wait here, against a hang (s, wall): the server answers a
#: loopback request in about a millisecond.
WAIT_S = 30.0
#: semver 2.0.0's own regular expression (semver.org), as BlueOS's extension manager checks
#: a tag.
SEMVER = re.compile(
    r"^(0|[1-9]\d*)\.(0|[1-9]\d*)\.(0|[1-9]\d*)"
    r"(?:-((?:0|[1-9]\d*|\d*[a-zA-Z-][0-9a-zA-Z-]*)(?:\.(?:0|[1-9]\d*|\d*[a-zA-Z-][0-9a-zA-Z-]*))*))?"
    r"(?:\+([0-9a-zA-Z-]+(?:\.[0-9a-zA-Z-]+)*))?$"
)


@pytest.fixture
def server():
    warnings: list[str] = []
    srv = PageServer("127.0.0.1", 0, warn=warnings.append)
    srv.warnings = warnings  # type: ignore[attr-defined]
    srv.start(poll_interval_s=0.02)
    try:
        yield srv
    finally:
        srv.close()


def get(srv: PageServer, path: str) -> tuple[int, dict[str, str], bytes]:
    try:
        with urllib.request.urlopen(srv.url.rstrip("/") + path, timeout=WAIT_S) as answer:
            return answer.status, dict(answer.headers), answer.read()
    except urllib.error.HTTPError as exc:
        return exc.code, dict(exc.headers), exc.read()


def raw_request(srv: PageServer, data: bytes) -> bytes:
    """Send `data` as it is and read the whole answer (the server closes after it)."""
    with socket.create_connection(srv.server_address[:2], timeout=WAIT_S) as s:
        s.sendall(data)
        chunks = []
        while chunk := s.recv(65536):
            chunks.append(chunk)
    return b"".join(chunks)


# --- BlueOS's service record and the page --------------------------------------------------


def test_register_service_is_the_record_blueos_helper_reads(server) -> None:
    status, headers, body = get(server, "/register_service")
    assert status == 200 and headers["Content-Type"] == "application/json"
    record = json.loads(body)
    # BlueOS's ServiceMetadata: these keys, strings, and the relative-paths flag
    required = {"name", "description", "icon", "company", "version", "webpage", "api"}
    assert required | {"works_in_relative_paths"} == set(record)
    assert all(isinstance(record[key], str) for key in required)
    assert record["works_in_relative_paths"] is True
    assert record["name"] and record["description"] and record["company"]
    assert record["icon"].startswith("mdi-")  # a Material Design icon, as BlueOS draws them
    # the package's version, semver, as pyproject.toml says
    assert SEMVER.match(record["version"]) and record["version"] == __version__
    if tomllib is not None:
        project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
        assert record["version"] == project["version"]
    # relative: behind BlueOS's proxy the API is under the extension's own sub-path
    assert not record["api"].startswith(("/", "http"))
    assert record == register_service()


def test_the_page_is_one_file_with_a_title_and_only_relative_links(server) -> None:
    status, headers, body = get(server, "/")
    assert status == 200 and headers["Content-Type"].startswith("text/html")
    html = body.decode()
    assert re.search(r"<title>[^<]*SELOS[^<]*</title>", html)
    assert "/*PAGE_CSS*/" not in html and "/*PAGE_JS*/" not in html  # both put inline
    # nothing from the internet, and no absolute path that a sub-path proxy would break
    assert not re.search(r"""(?:src|href)\s*=\s*["'](?:https?:|//|/)""", html)
    assert not re.search(r"""(?:fetch|import)\s*\(\s*["'`]/""", html)
    assert 'base + "api/state"' in html  # fetched relative to where the page is
    assert "http://" not in html.replace("http://www.w3.org/2000/svg", "")
    assert "https://" not in html
    assert get(server, "/index.html")[2] == body
    assert get(server, "/?from=blueos")[2] == body


@pytest.mark.parametrize(
    "path",
    ["/nope", "/api/state/x", "/api", "/%2e%2e/%2e%2e/etc/passwd", "/register_service/x", "/x.js"],
)
def test_a_bad_path_gets_404(server, path: str) -> None:
    status, _, body = get(server, path)
    assert status == 404 and json.loads(body) == {"error": "not found"}


def test_other_methods_are_not_served(server) -> None:
    answer = raw_request(server, b"POST /api/state HTTP/1.0\r\nContent-Length: 2\r\n\r\n{}")
    assert answer.startswith(b"HTTP/1.0 501 ")
    answer = raw_request(server, b"HEAD /api/state HTTP/1.0\r\n\r\n")
    assert answer.startswith(b"HTTP/1.0 200 ") and answer.endswith(b"\r\n\r\n")  # no body


def test_an_oversized_request_is_refused_and_the_server_carries_on(server) -> None:
    huge = b"GET / HTTP/1.0\r\nX-Filler: " + b"a" * (2 * webpage.MAX_REQUEST_BYTES) + b"\r\n\r\n"
    try:
        answer = raw_request(server, huge)
    except ConnectionResetError:  # closed while the rest was still being sent: refused too
        answer = b"HTTP/1.0 431 (reset)"
    assert answer.startswith(b"HTTP/1.0 431 ")
    assert get(server, "/api/state")[0] == 200
    assert server.failures >= 1 and server.warnings  # counted and said, not a traceback


def test_garbage_is_a_400_and_not_a_crash(server) -> None:
    # a TLS hello where a request line should be: http.server takes it for HTTP/0.9, whose
    # answer has no status line, only the error page
    answer = raw_request(server, b"\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03\r\n\r\n")
    assert b"400 - Bad request syntax" in answer
    answer = raw_request(server, b"GET / HTTP/9.9\r\n\r\n")
    assert b"505 - Cannot fulfill request" in answer
    assert get(server, "/")[0] == 200


def test_a_stalled_client_blocks_neither_another_client_nor_the_publisher(
    server, monkeypatch
) -> None:
    # half a request, then nothing: the server waits for the rest in that connection's
    # own thread, until the request deadline (shortened here from 5 s, so the test is quick)
    monkeypatch.setattr(webpage, "REQUEST_DEADLINE_S", 2.0)
    stalled = socket.create_connection(server.server_address[:2], timeout=WAIT_S)
    try:
        stalled.sendall(b"GET /api/state HTTP/1.0\r\nHost: vehicle")
        # the loop goes on publishing and another client is served meanwhile ...
        for seq in range(1, 6):
            server.publish(json.dumps({"seq": seq, "track": []}).encode())
            status, _, body = get(server, "/api/state")
            assert status == 200 and json.loads(body)["seq"] == seq
        # ... while the stalled connection is still open (its answer has not come yet)
        stalled.settimeout(0.0)
        with pytest.raises(BlockingIOError):
            stalled.recv(1)
        # and then it is told it was too slow, and closed
        stalled.settimeout(WAIT_S)
        answer = stalled.recv(4096)
        assert answer.startswith(b"HTTP/1.0 408 ")
    finally:
        stalled.close()


def test_more_stalled_clients_than_slots_are_closed_at_once_and_the_page_comes_back(
    server, monkeypatch
) -> None:
    monkeypatch.setattr(webpage, "REQUEST_DEADLINE_S", 2.0)
    stalled = [
        socket.create_connection(server.server_address[:2], timeout=WAIT_S)
        for _ in range(MAX_CONNECTIONS)
    ]
    try:
        for s in stalled:
            s.sendall(b"GET / HTTP/1.0\r\n")
        # every slot is held: one more is closed without an answer ...
        deadline = time.monotonic() + WAIT_S
        while server.refused == 0 and time.monotonic() < deadline:
            with socket.create_connection(server.server_address[:2], timeout=WAIT_S) as extra:
                extra.sendall(b"GET / HTTP/1.0\r\n\r\n")
                try:
                    closed_at_once = extra.recv(4096) == b""
                except ConnectionResetError:
                    closed_at_once = True
            if not closed_at_once:
                time.sleep(0.05)  # a stalled one had not been accepted yet
        assert server.refused >= 1
        # ... and once the stalled ones time out (408), the page is served again
        for s in stalled:
            assert s.recv(4096).startswith(b"HTTP/1.0 408 ")
        status = 0
        while status != 200 and time.monotonic() < deadline:
            try:
                status = get(server, "/")[0]
            except (ConnectionError, urllib.error.URLError):
                time.sleep(0.05)  # the last slot is released just after its answer
        assert status == 200
    finally:
        for s in stalled:
            s.close()


# --- the state document against the loop that built it -------------------------------------


class World:
    """The bridge's simulated vehicle, the real run loop with a page feed, and what the
    feed published (the loop's clock is the test's)."""

    def __init__(self) -> None:
        scenario = load_scenario(ROOT / "missions" / "paper.yaml")
        self.clock = Clock()
        self.link = LoopbackLink(VehicleCore(scenario, VehicleOptions()), wall=self.clock)
        self.link.gcs_upload(make_mission())
        self.published: list[bytes] = []
        self.feed = PageFeed(self.published.append)
        self.runner = Runner(
            CompanionConfig(),
            self.link,
            auto_engage=True,
            report=lambda line: None,
            clock=self.clock,
            page=self.feed,
        )

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds / STEP_S)):
            self.link.advance(STEP_S)
            self.clock.t += STEP_S
            self.runner.step(0.0)

    def run_to_a_document(self) -> None:
        """Step until the loop publishes: its state is then the document's."""
        count = len(self.published)
        while len(self.published) == count:
            self.run(STEP_S)

    @property
    def document(self) -> dict[str, Any]:
        return json.loads(self.published[-1])


def test_the_document_says_what_the_loop_knows() -> None:
    w = World()
    w.run(12.0)
    w.run_to_a_document()
    r = w.runner
    doc = w.document
    assert r.follower.phase is Phase.ENGAGED
    # one document per PUBLISH_S (0.2 s) of the loop's wall clock, at the first of its
    # 50 ms steps due (the fifth or, rounding, the sixth), numbered
    assert doc["seq"] == len(w.published) and doc["version"] == __version__
    assert 12.0 / 0.25 <= len(w.published) <= 12.0 / 0.2 + 2
    # the figures are the --status-json line's, of the same sample
    assert doc["status"] == json.loads(json.dumps(r._progress_fields()))
    assert doc["t_s"] == pytest.approx(r.t_s, abs=1e-3)
    out = r._last_output
    assert out is not None
    assert doc["command"]["t_s"] == pytest.approx(out.t_s, abs=1e-3)
    assert doc["command"]["cross_track_m"] == pytest.approx(out.cross_track_m, abs=1e-3)
    assert doc["leg"] == out.leg
    assert doc["autopilot"] == {"system_id": 1, "mode": "GUIDED", "armed": True, "lost": False}
    # the mission as the autopilot holds it: the paper's waypoints about its origin (the
    # round trip through latitude and longitude costs less than 2 cm)
    wps = doc["mission"]["waypoints"]
    assert len(wps) == len(PAPER_NE)
    for (n, e), (n0, e0) in zip(wps, PAPER_NE):
        assert (n, e) == (pytest.approx(n0, abs=0.02), pytest.approx(e0, abs=0.02))
    # the route: from where the vehicle engaged, then every waypoint
    assert doc["mission"]["route"][1:] == wps and doc["mission"]["route_waypoints"][0] is None
    # the paper's current: 1 m/s towards north-east (paper.yaml), once the estimate has
    # settled (its time constant is 2 s; 12 s have passed)
    cur = doc["current"]
    assert cur["valid"] is True
    assert cur["speed_m_s"] == pytest.approx(1.0, abs=0.1)
    assert math.degrees(cur["direction_rad"]) == pytest.approx(45.0, abs=6.0)
    # the vehicle: where the loop's last sample put it
    assert (doc["vehicle"]["north_m"], doc["vehicle"]["east_m"]) == (
        pytest.approx(r.currents.position_ne_m[0], abs=1e-3),
        pytest.approx(r.currents.position_ne_m[1], abs=1e-3),
    )
    # the setup the companion chose: the bridge's ArduSub is a SimpleROV-3 (FRAME_CONFIG 4,
    # no lateral thrust: surge) with a water-speed sensor (ARSPD_TYPE 13: crab from the
    # current estimate)
    setup = doc["setup"]
    assert setup["decided"] and setup["velocity_setpoint"] == "surge"
    assert setup["crab_source"] == "current" and setup["airspeed"] == "water"
    assert setup["autopilot_params"]["FRAME_CONFIG"] == 4
    assert setup["autopilot_params"]["ARSPD_TYPE"] == 13
    assert [d["name"] for d in setup["derived"]] == [
        "SEL_AU_YAWR", "SEL_AU_YAWA", "SEL_AU_CRN", "SEL_AU_CTRN"
    ]  # fmt: skip
    # every parameter of the companion's component, with its value as the file writes it
    params = {p["name"]: p for p in doc["parameters"]}
    assert list(params) == [d.name for d in PARAMS]
    assert params["SEL_SPEED"] == {
        "name": "SEL_SPEED", "key": "guidance.speed_m_s", "value": 1.0, "unit": "m/s"
    }  # fmt: skip
    assert params["SEL_VEL_SP"]["value"] == "auto"
    assert any(text == "engaged: 5 waypoints" for _, _, text in doc["events"])


def test_the_track_is_one_point_per_half_second_of_vehicle_time_with_its_cross_track() -> None:
    w = World()
    w.run(12.0)
    track = w.document["track"]
    times = [p[0] for p in track]
    # the first sample of every TRACK_STEP_S of vehicle time, on a grid from 0 (the samples
    # are 50 ms apart: the first point may be nearer its next one)
    steps = [round(b - a, 2) for a, b in itertools.pairwise(times)]
    assert set(steps[1:]) == {TRACK_STEP_S} and 0.0 < steps[0] <= TRACK_STEP_S
    assert all(math.floor(t / TRACK_STEP_S + 1e-6) > math.floor(s / TRACK_STEP_S + 1e-6)
               for s, t in itertools.pairwise(times))  # fmt: skip
    assert len(track) == pytest.approx(12.0 / TRACK_STEP_S, abs=2)
    # before engagement no cross-track error; after it, the guidance's
    assert track[0][3] is None and track[-1][3] is not None
    assert all(abs(p[3]) < 5.0 for p in track if p[3] is not None)


def test_the_document_is_strict_json_before_anything_is_known() -> None:
    published: list[bytes] = []
    feed = PageFeed(published.append)
    clock = Clock()
    scenario = load_scenario(ROOT / "missions" / "paper.yaml")
    link = LoopbackLink(VehicleCore(scenario, VehicleOptions()), wall=clock)
    runner = Runner(CompanionConfig(), link, clock=clock, page=feed)
    feed.tick(runner, clock.t)
    doc = json.loads(published[-1])
    assert doc["autopilot"] is None and doc["vehicle"] is None and doc["command"] is None
    assert doc["status"]["phase"] == "no_mission" and doc["track"] == []
    assert doc["setup"]["decided"] is False and doc["mission"]["waypoints"] == []
    feed.tick(runner, clock.t + 0.1)  # not due yet (PUBLISH_S)
    assert len(published) == 1


def test_the_track_of_a_long_run_stays_bounded_and_whole() -> None:
    feed = PageFeed(lambda body: None)
    hours = 3.0
    n = round(hours * 3600 * 20)
    for i in range(n):  # 20 Hz, along a straight line north at 1 m/s
        t = i / 20
        feed.on_sample(NavSample(t, t, 0.0, 0.0, 1.0, 0.0), None, 0.0)
    points = [json.loads(p) for p in feed._track]
    assert len(points) < MAX_TRACK_POINTS
    # the whole run is still drawn: the first point kept, the last one recent
    assert points[0][0] == 0.0 and points[-1][0] > hours * 3600 - 10.0
    gaps = {round(b[0] - a[0], 3) for a, b in itertools.pairwise(points)}
    assert len(gaps) == 1 and gaps.pop() > TRACK_STEP_S  # evenly thinned


def test_the_server_serves_what_the_loop_published(server) -> None:
    w = World()
    w.feed.publish = server.publish
    w.run(3.0)
    status, headers, body = get(server, "/api/state")
    assert status == 200 and headers["Content-Type"] == "application/json"
    assert headers["Cache-Control"] == "no-store"
    doc = json.loads(body)
    assert doc["seq"] == w.feed.seq and doc["status"]["phase"] == "engaged"


def test_the_loop_streams_every_setpoint_while_a_client_stalls(server, monkeypatch) -> None:
    monkeypatch.setattr(webpage, "REQUEST_DEADLINE_S", 60.0)
    w = World()
    w.feed.publish = server.publish
    w.run(3.0)
    before = sum(1 for _, m in w.link.received if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED")
    stalled = socket.create_connection(server.server_address[:2], timeout=WAIT_S)
    polling = threading.Event()

    def poll() -> None:
        while not polling.is_set():
            get(server, "/api/state")

    poller = threading.Thread(target=poll, daemon=True)
    poller.start()
    try:
        stalled.sendall(b"GET / HTTP/1.0\r\n")
        w.run(3.0)
    finally:
        polling.set()
        poller.join(timeout=WAIT_S)
        stalled.close()
    after = sum(1 for _, m in w.link.received if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED")
    assert after - before == 60  # one per sample at 20 Hz of vehicle time, none missed
    assert json.loads(get(server, "/api/state")[2])["seq"] == w.feed.seq


# --- switching it on ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "address"),
    [
        ("8780", ("0.0.0.0", 8780)),
        ("127.0.0.1:8780", ("127.0.0.1", 8780)),
        ("blueos.local:0", ("blueos.local", 0)),
        ("0", ("0.0.0.0", 0)),
    ],
)
def test_http_addresses(text: str, address: tuple[str, int]) -> None:
    assert parse_http_address(text) == address


@pytest.mark.parametrize("text", ["", ":80", "x:", "1.2.3.4:65536", "a b:1", "-h:1", "8780x"])
def test_bad_http_addresses(text: str) -> None:
    with pytest.raises(ValueError, match=r"expected \[HOST:\]PORT"):
        parse_http_address(text)


def test_a_port_taken_already_is_bad_input_in_one_line(capsys) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        code = companion_cli.main(
            ["run", "--connect", "udpin:127.0.0.1:0", "--http", f"127.0.0.1:{port}"]
        )
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip().splitlines()[-1] == (
        f"selos-companion: error: --http 127.0.0.1:{port}: cannot listen: Address already in use"
    )
    assert "Traceback" not in err


def test_the_configuration_key_switches_the_page_on_and_the_option_wins(
    tmp_path: Path, capsys
) -> None:
    config = tmp_path / "companion.yaml"
    config.write_text('page:\n  http: "127.0.0.1:0"\n')
    # no autopilot answers (nothing listens on the port this picked): exit 1 after 0.3 s,
    # with the page served meanwhile and closed on the way out
    code = companion_cli.main(
        ["run", "--connect", "udpin:127.0.0.1:0", "--config", str(config),
         "--connect-timeout", "0.3"]
    )  # fmt: skip
    err = capsys.readouterr().err
    assert code == 1 and re.search(r"operator's page on http://127\.0\.0\.1:\d+/", err), err
    with socket.socket() as taken:  # --http over the file's key: the option's port is used
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        code = companion_cli.main(
            ["run", "--connect", "udpin:127.0.0.1:0", "--config", str(config),
             "--http", f"127.0.0.1:{port}", "--connect-timeout", "0.3"]
        )  # fmt: skip
    assert code == 2 and f"--http 127.0.0.1:{port}: cannot listen" in capsys.readouterr().err


def test_a_connection_that_never_sends_is_closed_at_the_deadline_without_a_word(
    server, monkeypatch
) -> None:
    # what a browser does: it opens a spare connection ahead and may never use it
    monkeypatch.setattr(webpage, "REQUEST_DEADLINE_S", 0.5)
    with socket.create_connection(server.server_address[:2], timeout=WAIT_S) as idle:
        assert idle.recv(4096) == b""  # closed by the server, nothing said
    assert server.failures == 0 and not server.warnings
