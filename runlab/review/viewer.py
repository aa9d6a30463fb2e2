"""Opening written recordings: the native viewer (``--spawn``) or the web viewer (``--serve``).

Both hand the ``.rrd`` files to the ``rerun`` CLI rather than re-logging them through the SDK
(``rr.spawn`` / ``rr.serve_grpc`` + ``rr.serve_web_viewer`` serve one live recording stream): the
files are already complete, each with its own blueprint, and one server holds them all.
"""

from __future__ import annotations

import subprocess
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from runlab.review.verify import rerun_cli


class ViewerError(RuntimeError):
    """The viewer or web server did not start."""


@dataclass
class WebViewer:
    """A running ``rerun --serve-web`` process and the address a browser opens."""

    process: subprocess.Popen
    url: str
    web_port: int
    grpc_port: int

    def stop(self, timeout_s: float = 10.0) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout_s)

    def __enter__(self) -> WebViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def viewer_url(host: str, web_port: int, grpc_port: int) -> str:
    proxy = urllib.parse.quote(f"rerun+http://{host}:{grpc_port}/proxy", safe="")
    return f"http://{host}:{web_port}/?url={proxy}"


def serve_web(
    paths: Sequence[Path],
    web_port: int = 9090,
    grpc_port: int = 9876,
    bind: str = "127.0.0.1",
    startup_timeout_s: float = 30.0,
    log_file: Path | None = None,
) -> WebViewer:
    """Serve ``paths`` to the web viewer; returns once the page answers."""
    if not paths:
        raise ViewerError("no recordings to serve")
    args = [
        str(rerun_cli()),
        "--serve-web",
        "--bind",
        bind,
        "--web-viewer-port",
        str(web_port),
        "--port",
        str(grpc_port),
        *map(str, paths),
    ]
    out = open(log_file, "w") if log_file else subprocess.DEVNULL  # noqa: SIM115
    proc = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT)
    host = "127.0.0.1" if bind in ("0.0.0.0", "::") else bind
    viewer = WebViewer(proc, viewer_url(host, web_port, grpc_port), web_port, grpc_port)
    deadline = time.monotonic() + startup_timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise ViewerError(f"rerun --serve-web exited with {proc.returncode}: {args}")
        try:
            with urllib.request.urlopen(f"http://{host}:{web_port}/", timeout=2):
                return viewer
        except (urllib.error.URLError, ConnectionError, TimeoutError):
            time.sleep(0.2)
    viewer.stop()
    raise ViewerError(f"the web viewer did not answer on port {web_port} in {startup_timeout_s} s")


def spawn_native(paths: Sequence[Path]) -> subprocess.Popen:
    """Open the native viewer on ``paths``, detached (it outlives the stage)."""
    if not paths:
        raise ViewerError("no recordings to open")
    return subprocess.Popen(
        [str(rerun_cli()), *map(str, paths)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
