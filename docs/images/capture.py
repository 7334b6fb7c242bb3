"""Screenshot of a web page with headless Chromium, after waiting in real time.

Chromium's own ``--screenshot`` fires on the page's load event, before the Rerun web
viewer (WebAssembly, then WebGL through SwiftShader) has drawn anything, and
``--virtual-time-budget`` does not wait for it either. This script starts Chromium with
a DevTools port, loads the page, waits ``--wait`` seconds of wall time and saves
``Page.captureScreenshot``. It needs only tornado (a dependency of dask.distributed).

Usage::

    python docs/images/capture.py URL OUT.png [--wait 60] [--width 1600] [--height 1000]
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import subprocess
import tempfile
import time
import urllib.request
from typing import Any

from tornado.websocket import websocket_connect

#: Chromium flags: headless, no sandbox (root), no network chatter, software WebGL.
FLAGS = ["--headless", "--no-sandbox", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
PORT = 9333


async def capture(url: str, out: str, wait: float, width: int, height: int) -> None:
    """Loads ``url``, waits ``wait`` s and writes a PNG screenshot to ``out``."""
    profile = tempfile.mkdtemp(prefix="chromium-")
    chromium = subprocess.Popen(
        ["chromium", *FLAGS, f"--user-data-dir={profile}", f"--window-size={width},{height}",
         f"--remote-debugging-port={PORT}", "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(150):
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{PORT}/json") as answer:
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
        await asyncio.sleep(wait)
        shot = await call("Page.captureScreenshot", format="png")
        with open(out, "wb") as file:
            file.write(base64.b64decode(shot["result"]["data"]))
    finally:
        chromium.terminate()
        chromium.wait()


def main() -> None:
    """Parses the arguments and captures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("url")
    parser.add_argument("out")
    parser.add_argument("--wait", type=float, default=60.0, help="seconds to wait")
    parser.add_argument("--width", type=int, default=1600)
    parser.add_argument("--height", type=int, default=1000)
    args = parser.parse_args()
    asyncio.run(capture(args.url, args.out, args.wait, args.width, args.height))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
