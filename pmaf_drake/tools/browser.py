"""Screenshots of a Meshcat page (live, or a saved ``replay.html``) in headless Chromium.

The browser is driven through the DevTools protocol over a pipe (``--remote-debugging-pipe``: JSON
messages ended by a NUL byte on file descriptors 3 and 4), with the standard library only. This
lets the caller wait until the page has drawn everything (no object of Meshcat's scene is
still loading and their count has stopped changing) and run JavaScript before the picture (e.g. seek the replay's animation) instead of
guessing a time: ``chromium --screenshot --virtual-time-budget`` hangs on about one Meshcat page
in two on a loaded machine.

Needs the Debian package ``chromium`` (``apt-get install -y chromium``); :func:`find_chromium`
returns None without it. The flags are those known to work here (no GPU: SwiftShader renders
WebGL; no background networking, which the closed network refuses).
"""
from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Optional

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-quic", "--no-first-run", "--hide-scrollbars", "--mute-audio")

#: JavaScript: [objects in Meshcat's three.js scene, objects still loading] ([0, 0] before the
#: viewer exists). Meshcat parses a glTF mesh asynchronously and leaves the node's ``<object>`` an
#: empty group until then; a texture not yet decoded has no image.
COUNT_OBJECTS_JS = """(() => {
  if (typeof viewer === 'undefined' || !viewer.scene || !viewer.scene_tree) return [0, 0];
  let n = 0, pending = 0;
  viewer.scene.traverse((o) => {
    n += 1;
    const ms = o.material ? (Array.isArray(o.material) ? o.material : [o.material]) : [];
    for (const m of ms) if (m.map && !m.map.image) pending += 1;
  });
  const walk = (node, name) => {
    if (name === '<object>' && node.object.type === 'Group' && node.object.children.length === 0) pending += 1;
    for (const k in node.children) walk(node.children[k], k);
  };
  walk(viewer.scene_tree, '');
  return [n, pending];
})()"""


def find_chromium() -> Optional[str]:
    """The path of a Chromium executable, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


class BrowserError(RuntimeError):
    pass


class Chromium:
    """One headless Chromium with one page; use as a context manager."""

    def __init__(self, width: int = 1280, height: int = 800, executable: Optional[str] = None):
        self.executable = executable or find_chromium()
        if self.executable is None:
            raise BrowserError("chromium not found (apt-get install -y chromium)")
        self.width, self.height = int(width), int(height)
        self._profile = tempfile.TemporaryDirectory(prefix="pmaf_chromium_")
        import fcntl

        def high(fd):   # a copy at fd >= 10, so that moving it to 3 or 4 never overwrites the other
            copy = fcntl.fcntl(fd, fcntl.F_DUPFD, 10)
            os.close(fd)
            return copy

        r, self._to_browser = os.pipe()
        self._from_browser, w = os.pipe()
        to_browser_r, from_browser_w = high(r), high(w)
        # Chromium reads commands on fd 3 and writes replies on fd 4: a shell moves the pipes there
        # (bash: dash cannot name fds above 9; no preexec_fn, unsafe with a Meshcat server's threads).
        command = [self.executable, *CHROMIUM_FLAGS, f"--user-data-dir={self._profile.name}",
                   f"--window-size={self.width},{self.height}", "--remote-debugging-pipe", "about:blank"]
        self._proc = subprocess.Popen(
            ["/bin/bash", "-c", f'exec 3<&{to_browser_r} 4>&{from_browser_w} {to_browser_r}<&- {from_browser_w}>&- '
                              '&& exec "$@"', "sh", *command],
            pass_fds=(to_browser_r, from_browser_w), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=None if os.environ.get("PMAF_CHROMIUM_LOG") else subprocess.DEVNULL)
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buffer = b""
        self.messages: list = []   # the page's console messages and uncaught exceptions
        self._next_id = 0
        self._session = None

    # -- protocol --------------------------------------------------------------------------------
    def _send(self, method: str, params: Optional[dict] = None, session: Optional[str] = None) -> int:
        self._next_id += 1
        message = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        return self._next_id

    def _read_message(self, deadline: float) -> dict:
        import select

        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                raise BrowserError("chromium did not answer in time")
            ready, _, _ = select.select([self._from_browser], [], [], left)
            if ready:
                chunk = os.read(self._from_browser, 1 << 20)
                if not chunk:
                    raise BrowserError("chromium closed the connection")
                self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method: str, params: Optional[dict] = None, timeout: float = 60.0, page: bool = True) -> dict:
        """Sends one command (to the page's session unless ``page=False``) and returns its result."""
        sent = self._send(method, params, self._session if page else None)
        deadline = time.monotonic() + timeout
        while True:
            reply = self._read_message(deadline)
            if reply.get("method") in ("Runtime.exceptionThrown", "Runtime.consoleAPICalled", "Log.entryAdded"):
                self.messages.append(reply)
            if reply.get("id") == sent:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error']}")
                return reply.get("result", {})

    def evaluate(self, expression: str, timeout: float = 60.0):
        """The value of a JavaScript expression in the page (promises awaited)."""
        result = self.call("Runtime.evaluate", {"expression": expression, "returnByValue": True,
                                                "awaitPromise": True}, timeout=timeout)
        if "exceptionDetails" in result:
            raise BrowserError(f"JavaScript error: {result['exceptionDetails'].get('text')}")
        return result.get("result", {}).get("value")

    # -- page --------------------------------------------------------------------------------------
    def open(self, url: str, timeout: float = 60.0) -> None:
        """Loads ``url`` in the page."""
        if self._session is None:
            deadline = time.monotonic() + timeout
            while True:
                targets = self.call("Target.getTargets", page=False, timeout=timeout)["targetInfos"]
                pages = [t for t in targets if t.get("type") == "page"]
                if pages:
                    break
                if time.monotonic() > deadline:
                    raise BrowserError("chromium opened no page")
                time.sleep(0.1)
            self._session = self.call("Target.attachToTarget", {"targetId": pages[0]["targetId"], "flatten": True},
                                      page=False)["sessionId"]
            self.call("Runtime.enable")
            self.call("Log.enable")
            self.call("Emulation.setDeviceMetricsOverride", {"width": self.width, "height": self.height,
                                                             "deviceScaleFactor": 1, "mobile": False})
        self.call("Page.navigate", {"url": url}, timeout=timeout)

    def wait_for_meshcat(self, timeout: float = 300.0, settle: float = 2.0) -> int:
        """Waits until the page's Meshcat scene has had the same objects, none still loading, for
        ``settle`` seconds; returns the object count."""
        deadline = time.monotonic() + timeout
        last, since = None, time.monotonic()
        while time.monotonic() < deadline:
            n, pending = self.evaluate(COUNT_OBJECTS_JS) or (0, 0)
            if (n, pending) != last:
                last, since = (n, pending), time.monotonic()
            elif n > 0 and pending == 0 and time.monotonic() - since >= settle:
                return n
            time.sleep(0.25)
        raise BrowserError(f"the Meshcat page did not finish loading in {timeout:.0f} s ({last} objects, "
                           "still loading)")

    def render(self) -> None:
        """Makes Meshcat draw a frame and waits for two animation frames."""
        self.evaluate("viewer.set_dirty(); new Promise(r => requestAnimationFrame(() => "
                      "requestAnimationFrame(() => r(true))))")

    def screenshot(self, out) -> Path:
        """Writes the page as a PNG to ``out``."""
        data = self.call("Page.captureScreenshot", {"format": "png"})["data"]
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(base64.b64decode(data))
        return out

    def close(self) -> None:
        if self._proc.poll() is None:
            try:
                self.call("Browser.close", page=False, timeout=5.0)
            except BrowserError:
                pass
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        for fd in (self._to_browser, self._from_browser):
            try:
                os.close(fd)
            except OSError:
                pass
        self._profile.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def screenshot_meshcat(url: str, out, width: int = 1280, height: int = 800, before_js: Optional[str] = None,
                       timeout: float = 300.0) -> Path:
    """Opens a Meshcat page (``http://...`` live, or ``file://.../replay.html``), waits until it has
    drawn everything, runs ``before_js`` (if any), and writes a screenshot to ``out``."""
    with Chromium(width, height) as browser:
        browser.open(url, timeout=timeout)
        browser.wait_for_meshcat(timeout=timeout)
        if before_js:
            browser.evaluate(before_js)
        browser.render()
        return browser.screenshot(out)


def seek_replay_js(t: float) -> str:
    """JavaScript: pause the replay's animation at ``t`` seconds."""
    return f"viewer.animator.pause(); viewer.animator.seek({float(t)}); viewer.set_dirty(); true"
