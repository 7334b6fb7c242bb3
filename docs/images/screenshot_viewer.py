r"""Screenshot of a recording in the Rerun web viewer, with headless Chromium.

Serves the recording with the ``rerun`` binary (``rerun FILE --web-viewer`` on free
ports, 127.0.0.1 only, analytics off, no browser opened), loads the viewer in headless
Chromium over the DevTools protocol and takes screenshots until the page is drawn:
every ``--every`` seconds until ``--wait`` seconds have passed, or earlier once a
screenshot holds every colour given with ``--until-colour`` (for example the colour of
a metric series, drawn only once the data have arrived). Both processes are ended on
the way out. The viewer draws with WebGL on Chromium's software rasteriser
(SwiftShader), which takes tens of seconds on a busy machine.

Needs Chromium (``chromium`` on PATH; Debian: ``apt-get install chromium``) and tornado
(a dependency of dask.distributed, the ``dask`` extra). Usage::

    python docs/images/screenshot_viewer.py RUN.rrd OUT.png [--wait 240] \
        [--until-colour 230,159,0] [--width 1600] [--height 1000]

``tests/viewer/test_screenshot.py`` runs it on a small run and checks the picture.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
import urllib.parse
import urllib.request
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

#: Chromium flags: headless, no sandbox (root), no network chatter, software WebGL.
FLAGS = ["--headless", "--no-sandbox", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-breakpad", "--disable-crash-reporter",
         "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]


def chromium() -> str | None:
    """The Chromium (or Chrome) command on PATH, None if there is none."""
    for name in ("chromium", "chromium-browser", "google-chrome", "chromium-headless-shell"):
        if found := shutil.which(name):
            return found
    return None


def _end(process: subprocess.Popen[bytes]) -> None:
    """SIGTERM to the process group ``process`` leads, SIGKILL after 10 s."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGTERM)
    try:
        process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()


@contextlib.contextmanager
def serve(recording: Path) -> Iterator[str]:
    """The web viewer's URL for ``recording``, served while inside."""
    from qdmod.viewer.view import free_port, rerun_command, viewer_environment

    port, web_port = free_port(), free_port()
    log = tempfile.TemporaryFile()
    server = subprocess.Popen(
        [*rerun_command(), str(recording), "--bind", "127.0.0.1", "--port", str(port),
         "--web-viewer", "--web-viewer-port", str(web_port)],
        env={**viewer_environment(), "BROWSER": "true"}, stdin=subprocess.DEVNULL,
        stdout=log, stderr=log, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while True:
            log.seek(0)
            if re.search(rb"Hosting a web-viewer", log.read()):
                break
            if server.poll() is not None or time.monotonic() > deadline:
                log.seek(0)
                raise RuntimeError(f"the web viewer did not start: {log.read().decode()}")
            time.sleep(0.2)
        grpc = urllib.parse.quote(f"rerun+http://127.0.0.1:{port}/proxy", safe="")
        yield f"http://127.0.0.1:{web_port}/?url={grpc}"
    finally:
        _end(server)
        log.close()


def has_colours(png: bytes, colours: Sequence[tuple[int, int, int]], tolerance: int = 12,
                pixels: int = 20) -> bool:
    """Whether the picture has at least ``pixels`` pixels near each of ``colours``."""
    import io

    import numpy as np
    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int64)
    return all(int((np.abs(image - np.array(c)).max(axis=2) <= tolerance).sum()) >= pixels
               for c in colours)


async def _capture(url: str, out: Path, wait: float, every: float, width: int, height: int,
                   until: Sequence[tuple[int, int, int]]) -> bool:
    """Screenshots ``url`` into ``out`` until ``until`` colours show; True if they did."""
    from tornado.websocket import websocket_connect

    from qdmod.viewer.view import free_port

    browser = chromium()
    if browser is None:
        raise RuntimeError("no Chromium on PATH (Debian: apt-get install chromium)")
    port = free_port()
    profile = tempfile.mkdtemp(prefix="qdmod-chromium-")
    process = subprocess.Popen(
        [browser, *FLAGS, f"--user-data-dir={profile}", f"--window-size={width},{height}",
         f"--remote-debugging-port={port}", "about:blank"],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True)
    try:
        tabs: list[dict[str, Any]] = []
        for _ in range(300):
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json") as answer:
                    tabs = json.load(answer)
                break
            except OSError:
                time.sleep(0.2)
        page = next(t for t in tabs if t["type"] == "page")
        socket = await websocket_connect(page["webSocketDebuggerUrl"], max_message_size=1 << 28)
        counter = 0

        async def call(method: str, **params: Any) -> dict[str, Any]:
            nonlocal counter
            counter += 1
            socket.write_message(json.dumps({"id": counter, "method": method,
                                             "params": params}))
            while True:
                message = json.loads(await socket.read_message())
                if message.get("id") == counter:
                    return message

        await call("Emulation.setDeviceMetricsOverride", width=width, height=height,
                   deviceScaleFactor=1, mobile=False)
        await call("Page.navigate", url=url)
        deadline = time.monotonic() + wait
        while True:
            await asyncio.sleep(every)
            shot = await call("Page.captureScreenshot", format="png")
            png = base64.b64decode(shot["result"]["data"])
            out.write_bytes(png)
            if until and has_colours(png, until):
                return True
            if time.monotonic() > deadline:
                return not until
    finally:
        _end(process)
        shutil.rmtree(profile, ignore_errors=True)


def screenshot(recording: str | Path, out: str | Path, wait: float = 240.0,
               every: float = 5.0, width: int = 1600, height: int = 1000,
               until: Sequence[tuple[int, int, int]] = ()) -> bool:
    """Screenshot of ``recording`` in the web viewer, written to ``out`` (PNG).

    Returns whether the ``until`` colours showed within ``wait`` seconds (True when
    none are asked for); ``out`` holds the last screenshot either way.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with serve(Path(recording)) as url:
        return asyncio.run(_capture(url, out, wait, every, width, height, until))


def _colour(text: str) -> tuple[int, int, int]:
    r, g, b = (int(v) for v in text.split(","))
    return r, g, b


def main() -> None:
    """Parses the arguments and takes the screenshot."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("recording", help="an .rrd file")
    parser.add_argument("out", help="the PNG to write")
    parser.add_argument("--wait", type=float, default=240.0,
                        help="longest wait for the page, seconds (default 240)")
    parser.add_argument("--every", type=float, default=5.0,
                        help="seconds between screenshots (default 5)")
    parser.add_argument("--until-colour", type=_colour, action="append", default=[],
                        metavar="R,G,B", help="stop once this colour shows (repeatable)")
    parser.add_argument("--width", type=int, default=1600)
    parser.add_argument("--height", type=int, default=1000)
    args = parser.parse_args()
    drawn = screenshot(args.recording, args.out, args.wait, args.every, args.width,
                       args.height, args.until_colour)
    print(f"wrote {args.out}" + ("" if drawn else " (the colours asked for did not show)"))


if __name__ == "__main__":
    main()
