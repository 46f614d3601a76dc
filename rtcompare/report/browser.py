"""Open a report page in a real headless Chromium and check it (no extra Python dependency).

Chromium is driven through the DevTools protocol over ``--remote-debugging-pipe``
(JSON messages separated by NUL bytes; Chromium reads commands on fd 3 and
writes replies and events on fd 4). :func:`check_page` loads a file, waits for
the ``load`` event (fired after every non-lazy image finished, or failed, to
load), reads the state of every ``<img>``, collects console errors, uncaught
exceptions and failed requests, and takes a screenshot.

:func:`open_page` gives a :class:`Page` to drive (keys, pointer, wheel, drag) and
query; :mod:`.viewer_check` drives the scene pages' compare viewer with it.

Used by ``tests/test_browser.py`` and ``rtcompare report --check-browser``.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import subprocess
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from ..errors import RtcompareError

CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome")

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--hide-scrollbars",
    "--remote-debugging-pipe",
)

_IMAGES_JS = """JSON.stringify(Array.from(document.images).map(i => ({
  src: i.getAttribute('src'), complete: i.complete, naturalWidth: i.naturalWidth, naturalHeight: i.naturalHeight})))"""


class BrowserError(RtcompareError):
    """Chromium is missing, did not start, or did not answer."""


@dataclass
class PageCheck:
    """What the browser saw on one page.

    Attributes
    ----------
    url : str
    title : str
    images : list of dict
        ``src``, ``complete``, ``naturalWidth``, ``naturalHeight`` of every ``<img>``.
    console_errors : list of str
        ``console.error`` calls, uncaught exceptions, error log entries (e.g. a
        file that failed to load) and failed requests.
    screenshot : Path or None
    page_height : int, CSS pixels
    """

    url: str
    title: str = ""
    images: list[dict[str, Any]] = field(default_factory=list)
    console_errors: list[str] = field(default_factory=list)
    screenshot: Path | None = None
    page_height: int = 0

    @property
    def broken_images(self) -> list[str]:
        return [str(i["src"]) for i in self.images if not i.get("complete") or int(i.get("naturalWidth") or 0) <= 0]

    @property
    def ok(self) -> bool:
        return not self.broken_images and not self.console_errors


def find_chromium() -> str | None:
    for c in CHROMIUM_CANDIDATES:
        if os.access(c, os.X_OK):
            return c
    return shutil.which("chromium")


class _Pipe:
    """A DevTools-protocol connection over Chromium's fds 3 / 4."""

    def __init__(self, chromium: str, user_data_dir: str, timeout: float) -> None:
        cmd_r, cmd_w = os.pipe()  # we write commands, Chromium reads fd 3
        res_r, res_w = os.pipe()  # Chromium writes fd 4, we read
        # Move the child's ends above 10 so that dup2 onto 3 and 4 cannot clobber them.
        child_in = fcntl.fcntl(cmd_r, fcntl.F_DUPFD_CLOEXEC, 10)
        child_out = fcntl.fcntl(res_w, fcntl.F_DUPFD_CLOEXEC, 10)
        os.close(cmd_r)
        os.close(res_w)

        def _child_fds() -> None:
            os.dup2(child_in, 3)
            os.dup2(child_out, 4)

        args = [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={user_data_dir}", "about:blank"]
        try:
            self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, close_fds=False, preexec_fn=_child_fds)
        finally:
            os.close(child_in)
            os.close(child_out)
        self.w = cmd_w
        self.r = res_r
        self.buf = b""
        self.timeout = timeout
        self.next_id = 0
        self.events: list[dict[str, Any]] = []

    def close(self) -> None:
        try:
            self.send("Browser.close", wait=False)
        except (BrowserError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for fd in (self.w, self.r):
            try:
                os.close(fd)
            except OSError:
                pass
        if self.proc.stderr:
            self.proc.stderr.close()

    def _read_message(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self.buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise BrowserError("Chromium did not answer in time")
            ready, _, _ = select.select([self.r], [], [], left)
            if not ready:
                continue
            chunk = os.read(self.r, 1 << 20)
            if not chunk:
                err = self.proc.stderr.read().decode(errors="replace")[-2000:] if self.proc.stderr else ""
                raise BrowserError(f"Chromium closed the DevTools pipe (exit status {self.proc.poll()}): {err.strip()}")
            self.buf += chunk
        msg, _, self.buf = self.buf.partition(b"\0")
        return json.loads(msg)

    def send(self, method: str, params: dict[str, Any] | None = None, session: str | None = None, *, wait: bool = True) -> dict[str, Any]:
        self.next_id += 1
        mid = self.next_id
        msg: dict[str, Any] = {"id": mid, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self.w, json.dumps(msg).encode() + b"\0")
        if not wait:
            return {}
        deadline = time.monotonic() + self.timeout
        while True:
            m = self._read_message(deadline)
            if m.get("id") == mid:
                if "error" in m:
                    raise BrowserError(f"DevTools {method}: {m['error'].get('message', m['error'])}")
                return m.get("result", {})
            self.events.append(m)

    def wait_event(self, method: str, session: str | None = None) -> dict[str, Any]:
        for i, ev in enumerate(self.events):
            if ev.get("method") == method and (session is None or ev.get("sessionId") == session):
                return self.events.pop(i)
        deadline = time.monotonic() + self.timeout
        while True:
            m = self._read_message(deadline)
            if m.get("method") == method and (session is None or m.get("sessionId") == session):
                return m
            self.events.append(m)


def _errors_from(events: list[dict[str, Any]]) -> list[str]:
    out = []
    for ev in events:
        m, p = ev.get("method"), ev.get("params", {})
        if m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            out.append("console.error: " + " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", [])))
        elif m == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            out.append("exception: " + str(d.get("exception", {}).get("description") or d.get("text", "")))
        elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
            e = p["entry"]
            out.append(f"log: {e.get('text', '')} {e.get('url', '')}".strip())
        elif m == "Network.loadingFailed" and not p.get("canceled"):
            out.append(f"request failed: {p.get('errorText', '')} ({p.get('requestId', '')})")
    return out


class Page:
    """One page open in headless Chromium, to drive like a user (keys, pointer, wheel) and to query.

    Use :func:`open_page`; coordinates are CSS pixels of the viewport.
    """

    def __init__(self, pipe: _Pipe, session: str, url: str, width: int, height: int) -> None:
        self.pipe, self.session, self.url, self.width, self.height = pipe, session, url, width, height

    def evaluate(self, expression: str, *, await_promise: bool = False) -> Any:
        """The JSON value of a JS expression (a promise is awaited when asked)."""
        r = self.pipe.send("Runtime.evaluate", {"expression": expression, "returnByValue": True, "awaitPromise": await_promise}, self.session)
        if "exceptionDetails" in r:
            d = r["exceptionDetails"]
            raise BrowserError(f"page script failed: {d.get('exception', {}).get('description') or d.get('text', '')}")
        return r.get("result", {}).get("value")

    def key(self, key: str) -> None:
        """Press and release one printable key (e.g. ``"3"``)."""
        code = ord(key.upper()) if len(key) == 1 else 0
        base = {"key": key, "text": key, "unmodifiedText": key, "windowsVirtualKeyCode": code, "nativeVirtualKeyCode": code,
                "code": f"Digit{key}" if key.isdigit() else f"Key{key.upper()}"}
        self.pipe.send("Input.dispatchKeyEvent", {"type": "keyDown", **base}, self.session)
        self.pipe.send("Input.dispatchKeyEvent", {"type": "keyUp", **{k: v for k, v in base.items() if k not in ("text", "unmodifiedText")}}, self.session)

    def mouse(self, kind: str, x: float, y: float, *, button: str = "none", buttons: int = 0, click_count: int = 0) -> None:
        """``kind``: mouseMoved, mousePressed or mouseReleased."""
        self.pipe.send("Input.dispatchMouseEvent", {"type": kind, "x": x, "y": y, "button": button, "buttons": buttons, "clickCount": click_count}, self.session)

    def move(self, x: float, y: float) -> None:
        self.mouse("mouseMoved", x, y)

    def click(self, x: float, y: float) -> None:
        self.move(x, y)
        self.mouse("mousePressed", x, y, button="left", buttons=1, click_count=1)
        self.mouse("mouseReleased", x, y, button="left", click_count=1)

    def drag(self, x0: float, y0: float, x1: float, y1: float, steps: int = 5) -> None:
        self.move(x0, y0)
        self.mouse("mousePressed", x0, y0, button="left", buttons=1, click_count=1)
        for i in range(1, steps + 1):
            self.mouse("mouseMoved", x0 + (x1 - x0) * i / steps, y0 + (y1 - y0) * i / steps, button="left", buttons=1)
        self.mouse("mouseReleased", x1, y1, button="left", click_count=1)

    def wheel(self, x: float, y: float, delta_y: float) -> None:
        """One wheel step at (x, y); negative ``delta_y`` scrolls up (zooms in, in the viewer)."""
        self.pipe.send("Input.dispatchMouseEvent", {"type": "mouseWheel", "x": x, "y": y, "deltaX": 0, "deltaY": delta_y}, self.session)

    def scroll_into_view(self, selector: str) -> None:
        self.evaluate(f"document.querySelector({json.dumps(selector)}).scrollIntoView({{block: 'center'}})")

    def screenshot(self, path: str | os.PathLike, *, full: bool = False, max_height: int = 12000) -> Path:
        params: dict[str, Any] = {"format": "png"}
        if full:
            metrics = self.pipe.send("Page.getLayoutMetrics", session=self.session)
            size = metrics.get("cssContentSize") or metrics.get("contentSize") or {}
            params.update(captureBeyondViewport=True, clip={"x": 0, "y": 0, "width": self.width, "height": min(int(size.get("height", self.height)), max_height), "scale": 1})
        data = self.pipe.send("Page.captureScreenshot", params, self.session)["data"]
        shot = Path(path)
        shot.parent.mkdir(parents=True, exist_ok=True)
        shot.write_bytes(base64.b64decode(data))
        return shot

    def errors(self) -> list[str]:
        """Console errors, exceptions and failed requests seen so far."""
        return _errors_from(self.pipe.events)


@contextmanager
def open_page(page: str | os.PathLike, *, width: int = 1600, height: int = 1000, chromium: str | None = None, timeout: float = 60.0) -> Iterator[Page]:
    """Open an HTML file in headless Chromium, wait for its ``load`` event, yield a :class:`Page`.

    Raises
    ------
    BrowserError
        No Chromium, no such page, or Chromium did not start or answer.
    """
    exe = chromium or find_chromium()
    if not exe:
        raise BrowserError("chromium not found (install Debian's chromium: sh tools/system-deps.sh)")
    path = Path(page).resolve()
    if not path.is_file():
        raise BrowserError(f"{path}: no such page")
    url = path.as_uri()
    with tempfile.TemporaryDirectory(prefix="rtcompare-chromium-") as profile_dir:
        pipe = _Pipe(exe, profile_dir, timeout)
        try:
            target = pipe.send("Target.createTarget", {"url": "about:blank"})["targetId"]
            session = pipe.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
            for domain in ("Page", "Runtime", "Log", "Network"):
                pipe.send(f"{domain}.enable", session=session)
            pipe.send("Emulation.setDeviceMetricsOverride", {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False}, session)
            pipe.events.clear()  # nothing from about:blank counts
            pipe.send("Page.navigate", {"url": url}, session)
            pipe.wait_event("Page.loadEventFired", session)
            yield Page(pipe, session, url, width, height)
        finally:
            pipe.close()


def check_page(
    page: str | os.PathLike,
    *,
    screenshot: str | os.PathLike | None = None,
    width: int = 1600,
    height: int = 1000,
    max_screenshot_height: int = 12000,
    chromium: str | None = None,
    timeout: float = 60.0,
) -> PageCheck:
    """Load ``page`` (an HTML file) in headless Chromium and report what loaded.

    Parameters
    ----------
    page : path
    screenshot : path, optional
        Write a PNG of the whole page (up to ``max_screenshot_height`` CSS px).
    width, height : int
        Viewport in CSS pixels.
    chromium : str, optional
        The browser executable (``/usr/bin/chromium`` by default).
    timeout : float, seconds
        For each DevTools reply and for the page's load event.

    Raises
    ------
    BrowserError
        No Chromium, or it did not start or answer.
    """
    with open_page(page, width=width, height=height, chromium=chromium, timeout=timeout) as p:
        imgs = json.loads(p.evaluate(_IMAGES_JS))
        title = p.evaluate("document.title") or ""
        metrics = p.pipe.send("Page.getLayoutMetrics", session=p.session)
        size = metrics.get("cssContentSize") or metrics.get("contentSize") or {}
        result = PageCheck(url=p.url, title=title, images=imgs, page_height=int(size.get("height", height)))
        if screenshot is not None:
            result.screenshot = p.screenshot(screenshot, full=True, max_height=max_screenshot_height)
        result.console_errors = p.errors()
        return result
