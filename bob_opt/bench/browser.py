"""Headless Chromium driven over the DevTools protocol (a websocket), for the browser
tests and ``bob bench view``.

Debian's ``chromium`` package (``.ci/run`` installs it where it is missing), started with
no network services of its own and a fresh profile; every request the page makes is
recorded. Also: where a world point is on the page, and the pixel tests the pages are
judged by (the arm drawn, a view changed).
"""

from __future__ import annotations

import base64
import itertools
import json
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

#: The part of a 1000 x 700 window's screenshot below viser's notices and above the
#: replay's player (rows, columns).
VIEWPORT = (slice(160, 560), slice(0, 1000))
#: How many of the arm's pixels show that it is drawn.
ARM_MIN_PIXELS = 300

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
         "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-default-apps", "--disable-extensions", "--window-size=1000,700")


def chromium_path() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


class Browser:
    """One headless Chromium with one page; ``requests`` holds every URL it asked for."""

    def __init__(self, timeout: float = 30.0) -> None:
        from websockets.sync.client import connect

        exe = chromium_path()
        if exe is None:
            raise RuntimeError("chromium is not installed (apt-get install chromium)")
        self.profile = tempfile.mkdtemp(prefix="bob-chromium-")
        self.proc = subprocess.Popen([exe, *FLAGS, f"--user-data-dir={self.profile}",
                                      "--remote-debugging-port=0", "about:blank"],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = Path(self.profile) / "DevToolsActivePort"
        deadline = time.monotonic() + timeout
        while not port_file.exists() or len(port_file.read_text().splitlines()) < 2:
            if time.monotonic() > deadline or self.proc.poll() is not None:
                self.close()
                raise RuntimeError("chromium did not start its DevTools endpoint")
            time.sleep(0.05)
        port = port_file.read_text().splitlines()[0]
        self.ws = connect(f"ws://127.0.0.1:{port}{port_file.read_text().splitlines()[1]}",
                          max_size=None, open_timeout=timeout)
        self.ids = itertools.count(1)
        self.events: list[dict[str, Any]] = []
        self.requests: list[str] = []
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        self.call("Page.enable", session=True)
        self.call("Network.enable", session=True)
        self.call("Runtime.enable", session=True)

    def call(self, method: str, session: bool = False, timeout: float = 60.0,
             **params: Any) -> dict[str, Any]:
        msg_id = next(self.ids)
        msg: dict[str, Any] = {"id": msg_id, "method": method, "params": params}
        if session:
            msg["sessionId"] = self.session
        self.ws.send(json.dumps(msg))
        deadline = time.monotonic() + timeout
        while True:
            reply = json.loads(self.ws.recv(timeout=max(0.01, deadline - time.monotonic())))
            if reply.get("id") == msg_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                result: dict[str, Any] = reply.get("result", {})
                return result
            self._event(reply)

    def _event(self, event: dict[str, Any]) -> None:
        self.events.append(event)
        if event.get("method") == "Network.requestWillBeSent":
            self.requests.append(event["params"]["request"]["url"])

    def wait_for(self, method: str, timeout: float = 30.0) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        for event in self.events:
            if event.get("method") == method:
                return event
        while time.monotonic() < deadline:
            try:
                event = json.loads(self.ws.recv(timeout=max(0.01, deadline - time.monotonic())))
            except TimeoutError:
                break
            self._event(event)
            if event.get("method") == method:
                return dict(event)
        raise TimeoutError(f"no {method} within {timeout} s")

    def pump(self, seconds: float) -> None:
        """Take in events for ``seconds`` (the page keeps running meanwhile)."""
        deadline = time.monotonic() + seconds
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return
            try:
                self._event(json.loads(self.ws.recv(timeout=left)))
            except TimeoutError:
                return

    def navigate(self, url: str, timeout: float = 30.0) -> float:
        """Open ``url``; the seconds until its load event."""
        t0 = time.monotonic()
        self.call("Page.navigate", session=True, url=url)
        self.wait_for("Page.loadEventFired", timeout)
        return time.monotonic() - t0

    def evaluate(self, expression: str) -> Any:
        result = self.call("Runtime.evaluate", session=True, expression=expression, returnByValue=True)
        return result.get("result", {}).get("value")

    def drag(self, start: tuple[float, float], end: tuple[float, float], steps: int = 10,
             pause: float = 0.05) -> None:
        """Press the left button at page pixel ``start`` (x, y), move to ``end`` in ``steps``
        and release there: DevTools input events, as a mouse makes them."""
        def mouse(kind: str, xy: tuple[float, float], buttons: int, **extra: Any) -> None:
            self.call("Input.dispatchMouseEvent", session=True, type=kind, x=float(xy[0]),
                      y=float(xy[1]), button="left", buttons=buttons, **extra)

        mouse("mouseMoved", start, 0)  # hover first, as a hand would
        self.pump(0.3)
        mouse("mousePressed", start, 1, clickCount=1)
        for k in range(1, steps + 1):
            f = k / steps
            mouse("mouseMoved", (start[0] + f * (end[0] - start[0]), start[1] + f * (end[1] - start[1])), 1)
            self.pump(pause)
        mouse("mouseReleased", end, 0, clickCount=1)

    def screenshot(self) -> bytes:
        data = self.call("Page.captureScreenshot", session=True, format="png")["data"]
        return base64.b64decode(data)

    def close(self) -> None:
        try:
            if getattr(self, "ws", None) is not None:
                self.ws.close()
        finally:
            self.proc.kill()
            self.proc.wait(timeout=10)
            shutil.rmtree(self.profile, ignore_errors=True)


def page_pixel(camera: Any, rect: dict[str, float], point: Any) -> tuple[float, float]:
    """Where the world ``point`` [m] is on the page [CSS px]: a viser client's ``camera``
    (OpenCV frame: x right, y down, z forward; vertical ``fov``) over the canvas at ``rect``
    (its ``getBoundingClientRect()``)."""
    import viser.transforms as tf

    R = tf.SO3(np.asarray(camera.wxyz)).as_matrix()
    x, y, z = R.T @ (np.asarray(point, dtype=float) - np.asarray(camera.position))
    f = rect["height"] / 2 / np.tan(camera.fov / 2)
    return (float(rect["left"] + rect["width"] / 2 + f * x / z),
            float(rect["top"] + rect["height"] / 2 + f * y / z))


def pixels(png: bytes) -> np.ndarray:
    """A screenshot's RGB pixels (rows, columns, 3) as ints."""
    import io

    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def arm_pixels(img: np.ndarray) -> int:
    """Pixels of the arm's dark blue-grey in the viewport (its links are (70, 75, 90), shaded)."""
    r, g, b = (img[VIEWPORT][..., k] for k in range(3))
    return int(((b - r >= 8) & (np.maximum(r, b) < 175)).sum())


def changed(first: np.ndarray, second: np.ndarray) -> float:
    """The share of the viewport's pixels that differ between two screenshots."""
    return float(np.any(first[VIEWPORT] != second[VIEWPORT], axis=-1).mean())


def free_port() -> int:
    """A local TCP port free now."""
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port
