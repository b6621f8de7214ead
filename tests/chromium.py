"""A headless Chromium driven over the DevTools protocol, for the operator's page's test.

Chromium is started with `--remote-debugging-pipe`: it reads protocol commands from its
file descriptor 3 and writes answers and events to 4, each JSON message ended by a NUL
byte (the protocol's pipe transport). So the standard library is the whole client: no
websocket library, no driver. `Browser.evaluate` runs an expression in the page and
returns its value; `Browser.screenshot` writes a PNG.

`find_chromium()` is None when no Chromium is installed (the test then skips, saying so).
"""

from __future__ import annotations

import base64
import json
import os
import select
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any

#: Debian's name first, then the others a machine may have.
NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
#: Longest wait for one protocol answer (s, wall): a deadline against a hang; a loaded
#: machine starts Chromium in a few seconds.
ANSWER_TIMEOUT_S = 60.0


def find_chromium() -> str | None:
    for name in NAMES:
        path = shutil.which(name)
        if path is not None:
            return path
    return None


class BrowserError(RuntimeError):
    pass


class Browser:
    """One headless Chromium and one page in it (module docstring)."""

    def __init__(self, executable: str, profile_dir: Path, *, size: tuple[int, int]) -> None:
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()
        args = [
            executable,
            "--headless=new",
            "--remote-debugging-pipe",
            "--no-sandbox",  # CI runs as root, where Chromium's sandbox refuses to start
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--no-first-run",
            "--no-default-browser-check",
            "--disable-extensions",
            "--disable-background-networking",
            "--hide-scrollbars",
            f"--window-size={size[0]},{size[1]}",
            f"--user-data-dir={profile_dir}",
            "about:blank",
        ]
        # fds 3 and 4 in the child, whatever numbers the pipes have here (bash: dash takes
        # only one-digit descriptors in a redirection)
        shell = 'exec "$@" 3<&"$SELOS_CDP_IN" 4>&"$SELOS_CDP_OUT"'
        env = dict(os.environ, SELOS_CDP_IN=str(to_chrome_r), SELOS_CDP_OUT=str(from_chrome_w))
        self.stderr_path = profile_dir / "chromium.stderr"
        profile_dir.mkdir(parents=True, exist_ok=True)
        with self.stderr_path.open("wb") as err:
            self.proc = subprocess.Popen(
                ["bash", "-c", shell, "chromium", *args],
                pass_fds=(to_chrome_r, from_chrome_w),
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=err,
                env=env,
            )
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buffer = b""
        self._next_id = 0
        self.session: str | None = None

    def call(
        self, method: str, params: dict[str, Any] | None = None, *, session: bool = True
    ) -> Any:
        """The result of one protocol command (events in between are dropped)."""
        self._next_id += 1
        ident = self._next_id
        message: dict[str, Any] = {"id": ident, "method": method, "params": params or {}}
        if session and self.session is not None:
            message["sessionId"] = self.session
        os.write(self._to_chrome, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + ANSWER_TIMEOUT_S
        while True:
            for raw in self._read(deadline):
                answer = json.loads(raw)
                if answer.get("id") != ident:
                    continue
                if "error" in answer:
                    raise BrowserError(f"{method}: {answer['error']}")
                return answer.get("result", {})

    def _read(self, deadline: float) -> list[bytes]:
        left = deadline - time.monotonic()
        if left <= 0:
            raise BrowserError(f"no answer from Chromium within {ANSWER_TIMEOUT_S:g} s")
        ready, _, _ = select.select([self._from_chrome], [], [], left)
        if not ready:
            return []
        chunk = os.read(self._from_chrome, 1 << 20)
        if not chunk:
            raise BrowserError(f"Chromium exited: {self.stderr_tail()}")
        self._buffer += chunk
        *messages, self._buffer = self._buffer.split(b"\0")
        return messages

    def open(self, url: str) -> None:
        """A new page at `url`, and the session that drives it."""
        target = self.call("Target.createTarget", {"url": url}, session=False)["targetId"]
        self.session = self.call(
            "Target.attachToTarget", {"targetId": target, "flatten": True}, session=False
        )["sessionId"]
        self.call("Runtime.enable")

    def evaluate(self, expression: str) -> Any:
        result = self.call(
            "Runtime.evaluate", {"expression": expression, "returnByValue": True}
        )
        if "exceptionDetails" in result:
            raise BrowserError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def screenshot(self, path: Path) -> None:
        data = self.call("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": True})
        path.write_bytes(base64.b64decode(data["data"]))

    def stderr_tail(self) -> str:
        text = self.stderr_path.read_text(errors="replace").strip().splitlines()
        return text[-1] if text else "(nothing on stderr)"

    def close(self) -> None:
        try:
            if self.proc.poll() is None:
                try:
                    self.call("Browser.close", session=False)
                except (BrowserError, OSError):
                    self.proc.kill()
            self.proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10.0)
        finally:
            os.close(self._to_chrome)
            os.close(self._from_chrome)
