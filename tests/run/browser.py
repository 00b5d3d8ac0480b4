"""Open an HTML file in headless Chromium: the DOM after scripts ran, the console messages, a screenshot."""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

TIERS = {"browser"}
CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-default-apps", "--mute-audio", "--hide-scrollbars"]


def open_page(html: Path, screenshot: Path, size=(1280, 2400)) -> dict:
    url = html.resolve().as_uri()
    with tempfile.TemporaryDirectory() as prof:
        dom = subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={prof}", "--enable-logging=stderr", "--v=0",
                              "--virtual-time-budget=3000", "--dump-dom", url],
                             capture_output=True, text=True, timeout=120)
    with tempfile.TemporaryDirectory() as prof:
        shot = subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={prof}", f"--window-size={size[0]},{size[1]}",
                               "--virtual-time-budget=3000", f"--screenshot={screenshot}", url],
                              capture_output=True, text=True, timeout=120)
    console = [ln for ln in dom.stderr.splitlines() if "CONSOLE" in ln or "Uncaught" in ln]
    return {"dom": dom.stdout, "console": console, "stderr": dom.stderr, "shot_rc": shot.returncode,
            "dom_rc": dom.returncode}
