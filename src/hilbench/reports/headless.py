"""Load a page in headless Chromium and report console errors and what got drawn.

Talks the DevTools protocol over `--remote-debugging-pipe` (file descriptors 3 and 4,
NUL-terminated JSON), which needs no port, no websocket library and no network, so it
works the same on a CI runner with no internet. Used by the report's tests; also handy
by hand: ``python -m hilbench.reports.headless out/report.html``.
"""

from __future__ import annotations

import json
import os
import select
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

CHROMIUM_CANDIDATES = ("chromium", "chromium-browser", "google-chrome")

#: Measured in the page after load: every SVG chart and how much of it was laid out.
_PROBE = """(() => {
  const svgs = [...document.querySelectorAll('svg')].map(s => {
    const r = s.getBoundingClientRect();
    const lines = [...s.querySelectorAll('path.series, polyline')];
    const drawn = lines.filter(p => p.getTotalLength() > 1).length;
    const length = lines.reduce((a, p) => a + p.getTotalLength(), 0);
    return {id: s.id, cls: s.getAttribute('class'), w: r.width, h: r.height,
            lines: lines.length, drawn: drawn, length: length,
            shapes: s.querySelectorAll('circle, line.wall, polygon').length};
  });
  return JSON.stringify({title: document.title, svgs: svgs,
                         rows: document.querySelectorAll('#runs tr').length,
                         resources: performance.getEntriesByType('resource').map(e => e.name)});
})()"""


class BrowserError(RuntimeError):
    """Chromium is missing, crashed, or did not answer."""


@dataclass
class PageCheck:
    """What a headless load of a page showed."""

    title: str
    svgs: list[dict[str, Any]]
    table_rows: int
    console_errors: list[str] = field(default_factory=list)
    resources: list[str] = field(default_factory=list)  # every URL requested but the page


def find_chromium() -> str | None:
    """The path of a Chromium-like browser on PATH, or None."""
    for name in CHROMIUM_CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


class _Pipe:
    def __init__(self, proc: subprocess.Popen, to_browser: int, from_browser: int) -> None:
        self.proc, self.out, self.inp = proc, to_browser, from_browser
        self.buf = b""
        self.next_id = 0
        self.events: list[dict[str, Any]] = []

    def send(self, method: str, params: dict[str, Any] | None = None,
             session: str | None = None) -> int:
        self.next_id += 1
        msg: dict[str, Any] = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self.out, json.dumps(msg).encode() + b"\0")
        return self.next_id

    def _read(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self.buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise BrowserError("Chromium did not answer in time")
            ready, _, _ = select.select([self.inp], [], [], left)
            if ready:
                chunk = os.read(self.inp, 1 << 16)
                if not chunk:
                    raise BrowserError(f"Chromium closed the pipe (exit {self.proc.poll()})")
                self.buf += chunk
        raw, self.buf = self.buf.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method: str, params: dict[str, Any] | None = None,
             session: str | None = None, timeout: float = 30.0) -> dict[str, Any]:
        want = self.send(method, params, session)
        deadline = time.monotonic() + timeout
        while True:
            msg = self._read(deadline)
            if msg.get("id") == want:
                if "error" in msg:
                    raise BrowserError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)

    def wait_event(self, method: str, timeout: float = 30.0) -> dict[str, Any]:
        for i, e in enumerate(self.events):
            if e.get("method") == method:
                return self.events.pop(i)
        deadline = time.monotonic() + timeout
        while True:
            msg = self._read(deadline)
            if msg.get("method") == method:
                return msg
            self.events.append(msg)


def _errors(events: list[dict[str, Any]]) -> list[str]:
    out = []
    for e in events:
        m, p = e.get("method"), e.get("params", {})
        if m == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            what = d.get("exception", {}).get("description") or d.get("text", "")
            out.append(f"exception at {d.get('url', '')}:{d.get('lineNumber', 0) + 1}: {what}")
        elif m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            out.append("console.error: " + json.dumps(p.get("args", []))[:300])
        elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
            out.append("log: " + p["entry"].get("text", ""))
    return out


def check_page(page: Path, screenshot: Path | None = None, width: int = 1200,
               timeout: float = 60.0) -> PageCheck:
    """Load `page` (a local file) headless; return console errors and the laid-out SVGs."""
    chromium = find_chromium()
    if chromium is None:
        raise BrowserError("no Chromium on PATH (Debian: apt-get install chromium)")
    page = Path(page).resolve()
    with tempfile.TemporaryDirectory(prefix="hil-chromium-") as profile:
        to_r, to_w = os.pipe()      # we write, browser reads on fd 3
        from_r, from_w = os.pipe()  # browser writes on fd 4, we read

        def child_fds() -> None:
            # Copy both ends out of the way first: either may itself be fd 3 or 4.
            a, b = os.dup(to_r), os.dup(from_w)
            os.dup2(a, 3)
            os.dup2(b, 4)

        argv = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--disable-extensions",
                "--remote-debugging-pipe", f"--user-data-dir={profile}",
                f"--window-size={width},900", "about:blank"]
        proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, preexec_fn=child_fds,
                                pass_fds=(3, 4))
        os.close(to_r)
        os.close(from_w)
        pipe = _Pipe(proc, to_w, from_r)
        try:
            target = pipe.call("Target.createTarget", {"url": "about:blank"}, timeout=timeout)
            session = pipe.call("Target.attachToTarget", {"targetId": target["targetId"],
                                                          "flatten": True})["sessionId"]
            for domain in ("Page", "Runtime", "Log", "Network"):
                pipe.call(f"{domain}.enable", session=session)
            pipe.call("Page.navigate", {"url": page.as_uri()}, session=session)
            pipe.wait_event("Page.loadEventFired", timeout=timeout)
            probe = pipe.call("Runtime.evaluate", {"expression": _PROBE, "returnByValue": True},
                              session=session)
            if "exceptionDetails" in probe:
                raise BrowserError(f"probe failed: {probe['exceptionDetails']}")
            found = json.loads(probe["result"]["value"])
            if screenshot is not None:
                metrics = pipe.call("Page.getLayoutMetrics", session=session)
                size = metrics.get("cssContentSize") or metrics["contentSize"]
                shot = pipe.call("Page.captureScreenshot", {
                    "format": "png", "captureBeyondViewport": True,
                    "clip": {"x": 0, "y": 0, "width": size["width"],
                             "height": min(size["height"], 6000), "scale": 1}},
                    session=session)
                import base64

                Path(screenshot).write_bytes(base64.b64decode(shot["data"]))
            # Late console messages (there should be none: the page has no script).
            time.sleep(0.2)
            pipe.call("Runtime.evaluate", {"expression": "1"}, session=session)
            errors = _errors(pipe.events)
            pipe.send("Browser.close")
        finally:
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            os.close(to_w)
            os.close(from_r)
    requested = [e["params"]["request"]["url"] for e in pipe.events
                 if e.get("method") == "Network.requestWillBeSent"]
    fetched = {*requested, *found["resources"]} - {page.as_uri()}
    return PageCheck(title=found["title"], svgs=found["svgs"], table_rows=found["rows"],
                     console_errors=errors, resources=sorted(fetched))


if __name__ == "__main__":
    result = check_page(Path(sys.argv[1]),
                        Path(sys.argv[2]) if len(sys.argv) > 2 else None)
    print(json.dumps(result.__dict__, indent=1))
