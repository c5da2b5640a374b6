"""What the browser checks of the viewer share (tests/viewer/check.py and
first_use.py): the service started on a free port, headless Chromium through
Debian's chromedriver, waiting for the page's drawn signal, and reading
pixels of screenshots."""

import io
import json
import os
import re
import subprocess
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

from PIL import Image
from selenium import webdriver
from selenium.webdriver.chrome.service import Service

ROOT = Path(__file__).resolve().parents[2]
WIDTH, HEIGHT = 1280, 800
PASSED = []
FAILED = []


def check(ok, what):
    (PASSED if ok else FAILED).append(what)
    print(("ok   " if ok else "FAIL ") + what, flush=True)
    return ok


# --------------------------------------------------------------- service


class Viapoint:
    def __init__(self, binary, *flags):
        self.proc = subprocess.Popen(
            # A debug build on a busy machine can take seconds per plan: a
            # generous deadline keeps the answers the golden ones.
            [binary, "serve", "--log-format", "json", "--log", "info", "--deadline-ms", "120000", *flags],
            env={**os.environ, "VIAPOINT_BIND": "127.0.0.1:0"},
            stderr=subprocess.PIPE,
            text=True,
        )
        self.addr = None
        deadline = time.time() + 30
        while time.time() < deadline and self.addr is None:
            line = self.proc.stderr.readline()
            if not line:
                break
            m = re.search(r'"addr":"([^"]+)"', line)
            if m:
                self.addr = m.group(1)
        if self.addr is None:
            self.stop()
            raise SystemExit("the service did not report its address")
        # Keep draining its log so it never blocks on a full pipe.
        threading.Thread(target=lambda: [None for _ in self.proc.stderr], daemon=True).start()
        self.base = f"http://{self.addr}"

    def call(self, path, body=None, token=None):
        data = None if body is None else json.dumps(body).encode()
        req = urllib.request.Request(self.base + path, data=data, method="GET" if body is None else "POST")
        if body is not None:
            req.add_header("content-type", "application/json")
        if token:
            req.add_header("authorization", f"Bearer {token}")
        try:
            with urllib.request.urlopen(req, timeout=180) as r:
                return r.status, r.read()
        except urllib.error.HTTPError as e:
            return e.code, e.read()

    def json(self, path, body=None, token=None):
        status, raw = self.call(path, body, token)
        assert status == 200, f"{path}: {status} {raw[:300]!r}"
        return json.loads(raw)

    def stop(self):
        """SIGTERM, as an orchestrator would; the exit code (0 after a graceful shutdown)."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode


# --------------------------------------------------------------- browser


def browser():
    opts = webdriver.ChromeOptions()
    opts.binary_location = os.environ.get("CHROMIUM", "/usr/bin/chromium")
    for a in [
        "--headless=new",
        "--no-sandbox",
        "--disable-dev-shm-usage",
        f"--window-size={WIDTH},{HEIGHT}",
        # WebGL on the CPU: no GPU on CI.
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        "--ignore-gpu-blocklist",
        "--no-first-run",
        "--disable-extensions",
    ]:
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    # Debian's browser and driver only: never let selenium fetch one.
    os.environ.setdefault("SE_OFFLINE", "true")
    driver_path = os.environ.get("CHROMEDRIVER", "/usr/bin/chromedriver")
    d = webdriver.Chrome(service=Service(driver_path), options=opts)
    d.execute_cdp_cmd(
        "Emulation.setDeviceMetricsOverride", {"width": WIDTH, "height": HEIGHT, "deviceScaleFactor": 1, "mobile": False}
    )
    d.set_script_timeout(60)
    return d


def wait_state(d, states=("ready", "error"), timeout=90):
    """Waits until the page has finished loading (body[data-state]) and says
    it has drawn since (body[data-drawn], set two animation frames after the
    last answer is shown), then two frames more for changes that ask for no
    answer (a toggle, a scrub)."""
    deadline = time.time() + timeout
    st = None
    while time.time() < deadline:
        st, drawn = d.execute_script("return [document.body.dataset.state, document.body.dataset.drawn]")
        if st in states and drawn:
            d.execute_async_script(
                "const done = arguments[0]; requestAnimationFrame(() => requestAnimationFrame(() => done()))"
            )
            return st
        time.sleep(0.05)
    raise AssertionError(f"the page stayed {st!r} (not drawn) for {timeout} s")


def console(d, allow=()):
    """Console errors and warnings since the last call, less those matching `allow`."""
    bad = []
    for e in d.get_log("browser"):
        if e["level"] in ("SEVERE", "WARNING") and not any(a in e["message"] for a in allow):
            bad.append(f"{e['level']}: {e['message']}")
    return bad


def screenshot(d):
    return Image.open(io.BytesIO(d.get_screenshot_as_png())).convert("RGB")


def canvas_rect(d, cid="view"):
    r = d.execute_script(f"const r = document.getElementById('{cid}').getBoundingClientRect(); return [r.left, r.top, r.width, r.height]")
    return r


def block(img, x, y, half=3):
    px = []
    for dy in range(-half, half + 1):
        for dx in range(-half, half + 1):
            xx, yy = int(round(x)) + dx, int(round(y)) + dy
            if 0 <= xx < img.width and 0 <= yy < img.height:
                px.append(img.getpixel((xx, yy)))
    return px


def is_figure(p):
    # COLOURS.figure 0xe0b48a, lit or shaded.
    r, g, b = p
    return r > 80 and r > b + 20 and r >= g


def is_obstacle(p):
    r, g, b = p
    return b > 110 and b > r + 50 and b > g + 20


def is_background(p):
    # COLOURS.background 0x1e2228, or a grid line on it.
    r, g, b = p
    return max(r, g, b) < 110 and abs(r - g) < 20 and abs(b - g) < 20


def share(pixels, test):
    return sum(1 for p in pixels if test(p)) / max(1, len(pixels))
