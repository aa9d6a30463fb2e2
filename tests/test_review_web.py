"""The web viewer: serve a review recording (a store view) on localhost, load it in headless
Chromium (Debian ``chromium``), and check the screenshot is not blank.

Skipped, with the reason, where Chromium (``apt-get install -y chromium``) or the ``websockets``
package (for the DevTools protocol) is not installed. Set ``RUNLAB_SCREENSHOT`` to a file path to
keep the screenshot.
"""

from __future__ import annotations

import asyncio
import base64
import io
import json
import os
import shutil
import socket
import subprocess
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
TIMEOUT_S = 120.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _not_blank(png: bytes) -> bool:
    """A rendered viewer: many colours, and no single colour covering 90 % of the page (the
    loading page is one background colour and a bar)."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).reshape(-1, 3)
    colours, counts = np.unique(img, axis=0, return_counts=True)
    return len(colours) > 256 and counts.max() / counts.sum() < 0.9


async def _screenshot_when_rendered(ws_url: str, page: str, deadline: float) -> bytes:
    import websockets

    async with websockets.connect(ws_url, max_size=None) as ws:
        ids = iter(range(1, 1_000_000))

        async def call(method: str, **params):
            i = next(ids)
            await ws.send(json.dumps({"id": i, "method": method, "params": params}))
            while True:
                msg = json.loads(await ws.recv())
                if msg.get("id") == i:
                    return msg.get("result", {})

        await call("Page.enable")
        await call("Page.navigate", url=page)
        png = b""
        while time.monotonic() < deadline:
            await asyncio.sleep(3.0)
            png = base64.b64decode((await call("Page.captureScreenshot", format="png"))["data"])
            if _not_blank(png):
                await asyncio.sleep(3.0)  # let the data finish streaming in, then keep this one
                return base64.b64decode((await call("Page.captureScreenshot"))["data"])
        return png


@contextmanager
def _chromium(profile: Path) -> Iterator[str]:
    """Headless Chromium with WebGL on SwiftShader; yields its page's DevTools websocket and
    stops the browser however the block ends."""
    port_file = profile / "DevToolsActivePort"
    port_file.unlink(missing_ok=True)  # a reused profile keeps the last run's port
    proc = subprocess.Popen(
        [CHROMIUM, "--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
         "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--window-size=1280,800",
         f"--user-data-dir={profile}", "--remote-debugging-port=0", "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 30
        while not (port_file.is_file() and port_file.read_text().strip()):
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f"chromium did not open its DevTools port ({proc.poll()=})")
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        targets = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=10))
        yield next(t for t in targets if t["type"] == "page")["webSocketDebuggerUrl"]
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (apt-get install chromium)")
def test_web_viewer_renders_a_recording_in_headless_chromium(tmp_path):
    pytest.importorskip("websockets", reason="websockets (DevTools protocol client) not installed")
    from runlab.datasets.store import ClipStore
    from runlab.models.synthetic import synthetic_clips, write_store
    from runlab.review.config import load_review_config
    from runlab.review.store_view import record_store
    from runlab.review.viewer import serve_web
    from runlab.robot import load_g1

    # The store view of a small synthetic store: a real review recording that streams in fast
    # (the robot meshes would add ~8 MB to stream into a software-rendered viewer).
    write_store(tmp_path / "store", synthetic_clips(4, 2.0, joint_names=load_g1().joint_names))
    rrd = Path(record_store(tmp_path / "store.rrd", ClipStore(tmp_path / "store"), None,
                            load_review_config())["path"])  # fmt: skip
    started = time.monotonic()
    server = serve_web([rrd], _free_port(), _free_port(), log_file=tmp_path / "serve.log")
    with server as viewer, _chromium(tmp_path / "profile") as ws_url:
        png = asyncio.run(
            _screenshot_when_rendered(ws_url, viewer.url, time.monotonic() + TIMEOUT_S)
        )
    if os.environ.get("RUNLAB_SCREENSHOT"):
        Path(os.environ["RUNLAB_SCREENSHOT"]).write_bytes(png)
    assert _not_blank(png), f"blank web viewer after {time.monotonic() - started:.0f} s"
