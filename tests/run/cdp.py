"""Drive headless Chromium through the DevTools protocol over a pipe (no extra package, no port).

``with Page(url) as page:`` starts ``chromium --remote-debugging-pipe`` (commands on fd 3, replies
on fd 4, NUL-terminated JSON), attaches to its page and offers ``js(expr)`` (the value of a
JavaScript expression, awaited if it is a promise), ``click(selector)`` (a real mouse press and release
at the element's centre, after scrolling it into view), real input events (``mouse`` moves and wheel,
``drag``, ``key``) at viewport points (``rect(selector)``), ``wait(expr)`` and ``console`` (messages and
exceptions the page raised).
"""

from __future__ import annotations

import fcntl
import json
import os
import shlex
import subprocess
import tempfile
import time

from tests.run.browser import CHROMIUM, FLAGS

TIERS = {"browser"}


class CdpError(RuntimeError):
    pass


class Page:
    def __init__(self, url: str, size=(1280, 2000), timeout: float = 60.0):
        self.url, self.size, self.timeout = url, size, timeout
        self.console: list[str] = []
        self._id = 0
        self._buf = b""

    # --- process and pipe ---------------------------------------------------------------------
    def __enter__(self):
        self._prof = tempfile.TemporaryDirectory()
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()
        # the child's ends above fd 4, so that the shell's "3<&N 4>&M" cannot overwrite one with the other
        hi_r, hi_w = fcntl.fcntl(to_chrome_r, fcntl.F_DUPFD, 10), fcntl.fcntl(from_chrome_w, fcntl.F_DUPFD, 10)
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        to_chrome_r, from_chrome_w = hi_r, hi_w
        args = [CHROMIUM, *FLAGS, f"--user-data-dir={self._prof.name}", "--remote-debugging-pipe",
                f"--window-size={self.size[0]},{self.size[1]}", "about:blank"]
        # bash (dash takes one-digit fds only) puts our pipe ends on fds 3 and 4, where Chromium reads them
        cmd = f"exec {shlex.join(args)} 3<&{to_chrome_r} 4>&{from_chrome_w}"
        self._proc = subprocess.Popen(["bash", "-c", cmd], pass_fds=(to_chrome_r, from_chrome_w),
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        targets = self._send("Target.getTargets")["targetInfos"]
        page = next(t for t in targets if t["type"] == "page")
        self._session = self._send("Target.attachToTarget", targetId=page["targetId"], flatten=True)["sessionId"]
        for domain in ("Page", "Runtime"):
            self._send(f"{domain}.enable", session=True)
        self._send("Page.navigate", session=True, url=self.url)
        return self

    def __exit__(self, *exc):
        try:
            self._send("Browser.close")
        except Exception:  # already gone
            pass
        try:
            self._proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        os.close(self._to_chrome)
        os.close(self._from_chrome)
        self._prof.cleanup()
        return False

    def _read_message(self, deadline: float) -> dict:
        while b"\0" not in self._buf:
            if time.monotonic() > deadline:
                raise CdpError("Chromium did not answer in time")
            chunk = os.read(self._from_chrome, 1 << 16)
            if not chunk:
                raise CdpError("Chromium closed the pipe")
            self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return json.loads(raw)

    def _send(self, method: str, session: bool = False, **params):
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params}
        if session:
            msg["sessionId"] = self._session
        os.write(self._to_chrome, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + self.timeout
        while True:
            m = self._read_message(deadline)
            if m.get("method") == "Runtime.consoleAPICalled":
                p = m["params"]
                self.console.append(f"{p['type']}: " + " ".join(str(a.get("value", a.get("description")))
                                                               for a in p["args"]))
            elif m.get("method") == "Runtime.exceptionThrown":
                self.console.append("exception: " + json.dumps(m["params"]["exceptionDetails"])[:500])
            if m.get("id") == self._id:
                if "error" in m:
                    raise CdpError(f"{method}: {m['error']}")
                return m.get("result", {})

    # --- the page -----------------------------------------------------------------------------
    def js(self, expr: str):
        r = self._send("Runtime.evaluate", session=True, expression=expr, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in r:
            raise CdpError(f"{expr[:80]}: {r['exceptionDetails'].get('exception', {}).get('description')}")
        return r["result"].get("value")

    def wait(self, expr: str, timeout: float = 20.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                v = self.js(expr)
            except CdpError:
                v = None
            if v:
                return v
            time.sleep(0.05)
        raise CdpError(f"timed out waiting for {expr}")

    def rect(self, selector: str) -> dict:
        """The element's box in the viewport (left, top, width, height), after scrolling it into view."""
        box = self.js(f"""(function () {{
            var e = document.querySelector({json.dumps(selector)});
            if (!e) return null;
            e.scrollIntoView({{block: "center"}});
            var r = e.getBoundingClientRect();
            return {{left: r.left, top: r.top, width: r.width, height: r.height}};
        }})()""")
        if box is None:
            raise CdpError(f"no element {selector!r}")
        return box

    def mouse(self, kind: str, x: float, y: float, **kw) -> None:
        """One real mouse event: mousePressed, mouseReleased, mouseMoved, mouseWheel (deltaY=…)."""
        self._send("Input.dispatchMouseEvent", session=True, type=kind, x=x, y=y, **kw)

    def click(self, selector: str) -> None:
        r = self.rect(selector)
        x, y = r["left"] + r["width"] / 2, r["top"] + r["height"] / 2
        for kind in ("mousePressed", "mouseReleased"):
            self.mouse(kind, x, y, button="left", clickCount=1)

    def drag(self, x0: float, y0: float, x1: float, y1: float, steps: int = 6) -> None:
        """Press the left button at (x0, y0), move to (x1, y1) in steps, release."""
        self.mouse("mousePressed", x0, y0, button="left", buttons=1, clickCount=1)
        for k in range(1, steps + 1):
            self.mouse("mouseMoved", x0 + (x1 - x0) * k / steps, y0 + (y1 - y0) * k / steps, button="left", buttons=1)
        self.mouse("mouseReleased", x1, y1, button="left", buttons=0, clickCount=1)

    def key(self, key: str, code: str, vk: int) -> None:
        """A real key press (keyDown, keyUp) as the keyboard gives it: e.g. ("ArrowRight", "ArrowRight", 39)."""
        text = key if len(key) == 1 else ""
        self._send("Input.dispatchKeyEvent", session=True, type="keyDown" if text else "rawKeyDown", key=key,
                   code=code, windowsVirtualKeyCode=vk, text=text)
        self._send("Input.dispatchKeyEvent", session=True, type="keyUp", key=key, code=code, windowsVirtualKeyCode=vk)
