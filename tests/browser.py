"""Headless Chromium driven over the DevTools protocol on a pipe (``--remote-debugging-pipe``:
JSON messages separated by NUL bytes on file descriptors 3 and 4), with the standard library
only: no websocket client, no Playwright. WebGL runs on SwiftShader, Chromium's CPU GL."""

import base64
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

#: Debian's package (``apt-get install chromium``, as .ci/run installs it).
CHROMIUM_NAMES = ("chromium", "chromium-browser")
#: Flags for a closed network and no GPU: SwiftShader's WebGL, no background connections.
FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--disable-default-apps",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-quic",
    "--mute-audio",
    "--hide-scrollbars",
    "--remote-debugging-pipe",
)


_TRAMPOLINE = (
    "import fcntl, os, sys; "
    "a, b = (fcntl.fcntl(int(x), fcntl.F_DUPFD, 10) for x in sys.argv[1:3]); "
    "os.dup2(a, 3); os.dup2(b, 4); os.execv(sys.argv[3], sys.argv[3:])"
)


def chromium_path() -> str | None:
    """The Chromium executable on PATH, or None."""
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


class Chromium:
    """One headless Chromium with one page; `with Chromium() as browser: ...`."""

    def __init__(self, width: int, height: int, *, timeout: float = 60.0):
        self.timeout = timeout
        self._profile = tempfile.mkdtemp(prefix="probeopt-chromium-")
        # Chromium reads commands from fd 3 and writes replies to fd 4. A small Python
        # trampoline moves our pipe ends there (not preexec_fn: Python would run its at-fork
        # hooks, and JAX's warns; not sh: dash takes single-digit fds only).
        to_browser, self._write = os.pipe()
        self._read, from_browser = os.pipe()
        self._log = open(os.path.join(self._profile, "chromium.log"), "wb")
        command = [chromium_path(), *FLAGS, f"--user-data-dir={self._profile}",
                   f"--window-size={width},{height}", "about:blank"]  # fmt: skip
        self.process = subprocess.Popen(
            [sys.executable, "-c", _TRAMPOLINE, str(to_browser), str(from_browser), *command],
            pass_fds=(to_browser, from_browser),
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=self._log,
        )
        os.close(to_browser)
        os.close(from_browser)
        self._buffer = b""
        self._id = 0
        self.events: list[dict] = []
        try:
            target = self.call("Target.createTarget", url="about:blank")["targetId"]
            reply = self.call("Target.attachToTarget", targetId=target, flatten=True)
            self.session = reply["sessionId"]
            for domain in ("Page", "Runtime", "Log"):
                self.call(f"{domain}.enable", session=True)
            self.call("Emulation.setDeviceMetricsOverride", session=True, width=width,
                      height=height, deviceScaleFactor=1, mobile=False)  # fmt: skip
        except (RuntimeError, OSError) as error:
            log = self.log_tail()
            self.close()
            raise RuntimeError(f"chromium did not start: {error}; its log ends: {log}") from None

    def log_tail(self, size: int = 2000) -> str:
        """The end of Chromium's own log (stdout and stderr)."""
        self._log.flush()
        with open(self._log.name, "rb") as f:
            return f.read()[-size:].decode(errors="replace")

    def _message(self) -> dict:
        while b"\0" not in self._buffer:
            chunk = os.read(self._read, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed the DevTools pipe (see its log)")
            self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method: str, *, session: bool = False, **params) -> dict:
        """Send one DevTools command and return its result (events met meanwhile are kept in
        `events`). **Raises:** `RuntimeError` with the protocol's error."""
        self._id += 1
        message = {"id": self._id, "method": method, "params": params}
        if session:
            message["sessionId"] = self.session
        os.write(self._write, json.dumps(message).encode() + b"\0")
        while True:
            reply = self._message()
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def evaluate(self, expression: str):
        """The JSON value of a JavaScript expression in the page."""
        result = self.call("Runtime.evaluate", session=True, expression=expression,
                           returnByValue=True, awaitPromise=True)  # fmt: skip
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def open(self, url: str) -> None:
        self.call("Page.navigate", session=True, url=url)

    def wait_for(self, expression: str, *, poll: float = 0.1):
        """Poll `expression` until it is truthy; returns its value. **Raises:** `TimeoutError`
        after `timeout` seconds (a page that never gets ready)."""
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            value = self.evaluate(expression)
            if value:
                return value
            time.sleep(poll)
        raise TimeoutError(
            f"the page did not make {expression!r} true in {self.timeout} s; its console's "
            f"errors: {self.console_errors()}"
        )

    def screenshot(self, clip: dict) -> bytes:
        """A PNG of the page region `clip` {x, y, width, height} (CSS pixels = device pixels)."""
        reply = self.call("Page.captureScreenshot", session=True, format="png",
                          clip={**clip, "scale": 1}, captureBeyondViewport=False)  # fmt: skip
        data = reply["data"]
        return base64.b64decode(data)

    def console_errors(self) -> list[str]:
        """The page's console errors and log entries of level error seen so far."""
        out = []
        for event in self.events:
            params = event.get("params", {})
            if event.get("method") == "Runtime.exceptionThrown":
                out.append(str(params.get("exceptionDetails", {}).get("text")))
            elif event.get("method") == "Log.entryAdded" and params["entry"]["level"] == "error":
                out.append(params["entry"].get("text", ""))
        return out

    def close(self) -> None:
        try:
            self.call("Browser.close")
        except (RuntimeError, OSError):
            pass
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        for fd in (self._read, self._write):
            try:
                os.close(fd)
            except OSError:
                pass
        self._log.close()
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
