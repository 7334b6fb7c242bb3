"""Opening saved recordings: ``qdmod view RUN_DIR``."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

from qdmod.errors import MissingRunFolderError, NoDisplayError, ViewerError

#: File name of a run directory's recording (``qdmod run --out DIR --rerun...``).
RECORDING_NAME = "recording.rrd"
#: The address a viewer qdmod starts listens on unless told otherwise: this machine
#: only (Rerun's own default is every interface, ``0.0.0.0``).
DEFAULT_BIND = "127.0.0.1"
#: Addresses that listen on every interface; a viewer bound to one is reached locally
#: at 127.0.0.1.
_EVERY_INTERFACE = ("0.0.0.0", "::", "")


def display_problem() -> str | None:
    """Why a native viewer window cannot open here, or None if it can.

    On Linux a window needs ``DISPLAY`` (X11) or ``WAYLAND_DISPLAY``/``WAYLAND_SOCKET``
    (Wayland); other systems are assumed to have a display.
    """
    if not sys.platform.startswith("linux"):
        return None
    if any(os.environ.get(name) for name in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")):
        return None
    return "no display (neither DISPLAY nor WAYLAND_DISPLAY is set)"


def local_address(bind: str) -> str:
    """The host to reach a server bound to ``bind`` from this machine (IPv6 in brackets)."""
    host = "127.0.0.1" if bind in _EVERY_INTERFACE else bind
    return f"[{host}]" if ":" in host else host


def _listening(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host.strip("[]"), port), timeout=0.5):
            return True
    except OSError:
        return False


def spawn_viewer(port: int, bind: str = DEFAULT_BIND, timeout: float = 30.0) -> str:
    """Starts a native Rerun viewer listening on ``bind:port``; its gRPC proxy URL.

    What ``rerun.spawn`` does, but on ``bind`` (``rerun.spawn`` has no such parameter and
    its viewer listens on every interface). A viewer already listening on the port is
    used as it is.

    Raises
    ------
    NoDisplayError
        If there is no display for its window (:func:`display_problem`).
    RuntimeError
        If the viewer exits, or does not listen within ``timeout`` seconds.
    """
    host = local_address(bind)
    url = f"rerun+http://{host}:{port}/proxy"
    if _listening(host, port):
        return url
    problem = display_problem()
    if problem is not None:
        raise NoDisplayError(f"cannot spawn the Rerun viewer: {problem}; save the recording "
                             "(--rerun-save) and open it with 'qdmod view RUN --web'")
    viewer = subprocess.Popen(
        [*rerun_command(), "--port", str(port), "--bind", bind, "--memory-limit", "75%",
         "--expect-data-soon"],
        stdin=subprocess.DEVNULL, start_new_session=True,
        env={**os.environ, "RERUN_APP_ONLY": "true"})  # as rerun.spawn sets it
    deadline = time.monotonic() + timeout
    while not _listening(host, port):
        if viewer.poll() is not None:
            raise ViewerError(f"the Rerun viewer exited with status {viewer.returncode} "
                               f"before listening on {bind}:{port}")
        if time.monotonic() > deadline:
            raise ViewerError(f"the Rerun viewer did not listen on {bind}:{port} within "
                               f"{timeout:g} s")
        time.sleep(0.05)
    return url


def find_recording(path: str | Path) -> Path:
    """The recording of a run directory, or ``path`` itself if it is an ``.rrd`` file.

    A directory's recording is ``DIR/recording.rrd`` if it exists, else its only
    ``.rrd`` file, else its most recently modified one.

    Raises
    ------
    FileNotFoundError
        No such file or directory, or no ``.rrd`` file in the directory.
    """
    path = Path(path)
    if path.is_file():
        return path
    if not path.is_dir():
        raise MissingRunFolderError(f"no run directory or recording {path}")
    if (path / RECORDING_NAME).is_file():
        return path / RECORDING_NAME
    found = sorted(path.glob("*.rrd"), key=lambda p: p.stat().st_mtime)
    if not found:
        raise MissingRunFolderError(
            f"{path} holds no Rerun recording (.rrd); record one with "
            f"'qdmod run --out {path} --rerun-save {path / RECORDING_NAME}'")
    return found[-1]


def rerun_command() -> list[str]:
    """The ``rerun`` CLI as a command: on PATH, beside this Python, or ``python -m rerun``."""
    found = shutil.which("rerun")
    if found:
        return [found]
    beside = Path(sys.executable).with_name("rerun")
    if beside.exists():
        return [str(beside)]
    return [sys.executable, "-m", "rerun"]


def open_viewer(path: str | Path, web: bool = False, wait: bool = True,
                bind: str = DEFAULT_BIND) -> int:
    """Opens a recording (see :func:`find_recording`) in the Rerun viewer.

    Parameters
    ----------
    path : str or Path
        A run directory or an ``.rrd`` file.
    web : bool
        Serve the web viewer (``rerun FILE --web-viewer``) instead of the native one.
    wait : bool
        Wait until the viewer exits and return its exit status; otherwise return 0 at
        once, the viewer running on.
    bind : str
        The address the viewer's servers listen on (``rerun --bind``): its gRPC server
        (port 9876, native and web) and the web viewer's HTTP server (port 9090).
        Default 127.0.0.1, this machine only; ``0.0.0.0`` for every interface.

    Raises
    ------
    NoDisplayError
        For the native viewer where there is no display (:func:`display_problem`).
    """
    recording = find_recording(path)
    if not web and (problem := display_problem()) is not None:
        raise NoDisplayError(f"cannot open the native Rerun viewer: {problem}; use "
                             f"'qdmod view {path} --web' and open the address it prints "
                             "in a browser")
    command = [*rerun_command(), str(recording), "--bind", bind]
    if web:
        command.append("--web-viewer")
    if not wait:
        subprocess.Popen(command, start_new_session=True)
        return 0
    return subprocess.call(command)
