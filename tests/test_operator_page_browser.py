"""The operator's page as a person sees it: a real headless Chromium (tests/chromium.py)
opens the page of a running `selos-companion run --http` that follows the paper mission
against a running `selos-bridge serve`, over loopback UDP on ports the system picks.

The test waits until the page draws the track (its JavaScript has fetched `api/state` and
drawn the SVG), reads the figures as the page shows them, text and all, saves a
screenshot (its path is printed), and then checks those figures against the companion's
own MCAP log: the `/guidance/state` and `/vehicle/nav` records of the very sample the
page showed (the page says which: `data-sample-t`). Without Chromium the test skips and
says why; `.ci/run` installs it.
"""

from __future__ import annotations

import json
import math
import re
import struct
import time
from pathlib import Path
from typing import Any

import pytest
from chromium import Browser, find_chromium

from companion.logs.reader import read_log
from sim_bridge.lab.demo import (
    MISSIONS,
    START_TIMEOUT_S,
    Proc,
    bridge_command,
    bridge_ready,
    companion_command,
    companion_port,
)

pytestmark = pytest.mark.integration

#: Bridge speed-up: the paper mission's 60 s of vehicle time in about 12 s of wall time,
#: long enough for the page (polling at 4 Hz) to be seen mid-mission.
SPEEDUP = 5.0
#: Wall time allowed for the page to show the track (s): a deadline against a hang.
PAGE_TIMEOUT_S = 90.0
#: Track points to wait for: 10 s of vehicle time engaged, past the first waypoint.
MIN_TRACK_POINTS = 20
WINDOW = (1400, 1100)

#: What the page shows, read in one go (so every figure is of one document).
READ_PAGE = """(() => {
  // about:blank is "complete" too, before the page's navigation commits
  if (document.readyState !== "complete" || !document.getElementById("link")) return null;
  const text = (id) => document.getElementById(id).textContent;
  return {dataset: Object.assign({}, document.body.dataset), title: document.title,
    link: text("link"), phase: text("phase"), leg: text("leg"), legSub: text("leg-sub"),
    xte: text("xte"), dtgLeg: text("dtg-leg"), etaLeg: text("eta-leg"), speed: text("speed"),
    currentSpeed: text("current-speed"), currentDir: text("current-dir"),
    trackPoints: (document.getElementById("track-line") || {points: {length: 0}}).points.length,
    waypointsDrawn: Array.from(document.querySelectorAll("#plan text"))
      .filter((t) => /^WP \\d+$/.test(t.textContent)).length,
    setupRows: document.querySelectorAll("#setup tr").length,
    paramRows: document.querySelectorAll("#params tbody tr").length};
})()"""


def _page_url(companion: Proc) -> str:
    found = companion.wait_stderr(r"operator's page on (http://\S+)", START_TIMEOUT_S)
    if found is None:
        raise AssertionError(f"the companion named no page: {companion.last_error()}")
    return found.group(1)


def _start(out: Path) -> tuple[list[Proc], str]:
    """Uploader, companion (with its page) and bridge, as `make demo` starts them."""
    procs: list[Proc] = []
    uploader = Proc(
        "upload",
        companion_command(
            "upload", str(MISSIONS / "paper.waypoints"), "--connect", "udpin:127.0.0.1:0",
            "--timeout", f"{START_TIMEOUT_S:g}",
        ),
        out / "upload.log",
    )  # fmt: skip
    procs.append(uploader)
    companion = Proc(
        "companion",
        companion_command(
            "run", "--connect", "udpin:127.0.0.1:0", "--engage", "--http", "127.0.0.1:0",
            "--log", str(out / "companion.mcap"), "--connect-timeout", f"{START_TIMEOUT_S:g}",
        ),
        out / "companion.log",
    )  # fmt: skip
    procs.append(companion)
    to_companion = companion_port(companion, START_TIMEOUT_S)
    to_gcs = companion_port(uploader, START_TIMEOUT_S)
    assert to_companion is not None, companion.last_error()
    assert to_gcs is not None, uploader.last_error()
    url = _page_url(companion)
    bridge = Proc(
        "bridge",
        bridge_command(
            "serve", str(MISSIONS / "paper.yaml"), "--link", f"udpout:127.0.0.1:{to_gcs}",
            "--link", f"udpout:127.0.0.1:{to_companion}", "--speedup", f"{SPEEDUP:g}",
        ),
        out / "bridge.log",
    )  # fmt: skip
    procs.append(bridge)
    assert bridge_ready(bridge, START_TIMEOUT_S) is not None, bridge.last_error()
    assert uploader.popen.wait(timeout=START_TIMEOUT_S) == 0, uploader.last_error()
    return procs, url


def _wait_for_the_track(browser: Browser) -> dict[str, Any]:
    deadline = time.monotonic() + PAGE_TIMEOUT_S
    seen: dict[str, Any] | None = None
    while time.monotonic() < deadline:
        seen = browser.evaluate(READ_PAGE)
        if (
            seen is not None
            and seen["phase"] == "engaged"
            and seen["trackPoints"] >= MIN_TRACK_POINTS
            and seen["dataset"].get("sampleT")
            and seen["legSub"].startswith("route leg ")
            and int(seen["legSub"].split()[-1]) >= 2
        ):
            return seen
        time.sleep(0.1)
    raise AssertionError(f"the page did not show the track within {PAGE_TIMEOUT_S:g} s: {seen}")


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def _number(text: str) -> float:
    found = re.fullmatch(r"[+-]?\d+(?:\.\d+)?", text.strip())
    assert found, f"not a figure: {text!r}"
    return float(text)


def _at(records: list[tuple[int, dict[str, Any]]], t_s: float) -> dict[str, Any]:
    """The record of the sample at vehicle time `t_s` (the page rounds it to 1 ms)."""
    best = min(records, key=lambda r: abs(r[1]["t_s"] - t_s))[1]
    assert abs(best["t_s"] - t_s) < 1e-3, (best["t_s"], t_s)
    return best


def test_the_page_shows_the_track_and_the_logs_figures(tmp_path: Path, capsys) -> None:
    executable = find_chromium()
    if executable is None:
        pytest.skip(
            "chromium is not installed (Debian: apt-get install chromium): the operator's "
            "page cannot be tested in a browser here"
        )
    procs, url = _start(tmp_path)
    shot = tmp_path / "operator_page.png"
    try:
        browser = Browser(executable, tmp_path / "chromium", size=WINDOW)
        try:
            browser.open(url)
            page = _wait_for_the_track(browser)
            browser.screenshot(shot)
        finally:
            browser.close()
    finally:
        codes = {p.name: p.stop() for p in reversed(procs)}
    with capsys.disabled():
        print(f"\n  operator's page screenshot: {shot}")
    assert codes["companion"] == 0, (tmp_path / "companion.log").read_text()
    # what a person sees: the title, a live page, the mission's five waypoints drawn, the
    # setup and the parameters listed
    assert "SELOS" in page["title"] and page["link"] in ("live", "telemetry stale")
    assert page["waypointsDrawn"] == 5 and page["setupRows"] >= 6 and page["paramRows"] == 14
    width, height = _png_size(shot)
    assert width == WINDOW[0] and height >= WINDOW[1] * 0.5 and shot.stat().st_size > 20_000
    # ... and its figures are those the companion logged for the sample the page showed
    log = read_log(tmp_path / "companion.mcap")
    t_s = float(page["dataset"]["sampleT"])
    state = _at(log.topic("/guidance/state"), t_s)
    nav = _at(log.topic("/vehicle/nav"), t_s)
    assert page["legSub"] == f"route leg {state['leg']}"
    # rounded twice: to 3 decimals in api/state (2 for distances, 4 for angles in rad),
    # then to 2 on the page (1 for distances, whole degrees): half of each last digit
    assert _number(page["xte"]) == pytest.approx(state["cross_track_m"], abs=0.00551)
    assert _number(page["dtgLeg"]) == pytest.approx(state["dtg_leg_m"], abs=0.0551)
    assert _number(page["currentSpeed"]) == pytest.approx(state["current_speed_m_s"], abs=0.00551)
    direction_deg = math.degrees(state["current_direction_rad"]) % 360.0
    assert _number(page["currentDir"].rstrip("°")) == pytest.approx(direction_deg, abs=0.51)
    speed = math.hypot(nav["vel_north_m_s"], nav["vel_east_m_s"])
    assert _number(page["speed"]) == pytest.approx(speed, abs=0.00551)
    # the leg's figure names the waypoint the route leg heads for (the route starts where
    # the vehicle engaged, so leg 0 heads for waypoint 1, leg k for waypoint k + 1)
    assert page["leg"] == f"to WP {state['leg'] + 1} of 5"
    # the track drawn is the log's positions up to that sample, the first of every 0.5 s
    # of vehicle time (companion.run.pagestate's rule, replayed on the log)
    kept, next_t_s = 0, -math.inf
    for _, nav_record in log.topic("/vehicle/nav"):
        if next_t_s <= nav_record["t_s"] <= t_s:
            kept += 1
            next_t_s = (math.floor(nav_record["t_s"] / 0.5) + 1.0) * 0.5
    assert page["trackPoints"] == kept
    json.dumps(page)  # all of it plain values
