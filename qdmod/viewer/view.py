"""Opening saved recordings (``qdmod view RUN_DIR``) and starting Rerun viewers.

Every viewer qdmod starts (:func:`open_viewer`, :func:`spawn_viewer`):

* runs the ``rerun`` binary itself (:func:`rerun_command`), not the Python wrapper
  around it, which would be left running when killed;
* has Rerun's analytics off (:func:`viewer_environment`): rerun-sdk 0.41 turns them
  off when the variable ``CI`` is set, so its children get ``CI=1`` unless the user
  opted in with ``FORCE_RERUN_ANALYTICS`` (Rerun's own override);
* listens on 127.0.0.1 unless told otherwise (:data:`DEFAULT_BIND`).

:func:`open_viewer` (``qdmod view``) owns its viewer: it starts it in a process group
of its own and ends that group when it returns, is interrupted, gets SIGTERM or SIGHUP
(and, on Linux, when ``qdmod view`` itself is killed, through the parent-death
signal). A port already taken, for example by a viewer some other program left
running, is never streamed into: the viewer gets a free port and one line says so.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType

from qdmod.errors import MissingRunFolderError, NoDisplayError, ViewerError

#: File name of a run directory's recording (``qdmod run --out DIR --rerun...``).
RECORDING_NAME = "recording.rrd"
#: The address a viewer qdmod starts listens on unless told otherwise: this machine
#: only (Rerun's own default is every interface, ``0.0.0.0``).
DEFAULT_BIND = "127.0.0.1"
#: Addresses that listen on every interface; a viewer bound to one is reached locally
#: at 127.0.0.1.
_EVERY_INTERFACE = ("0.0.0.0", "::", "")
#: Rerun's default ports: the viewer's gRPC server and the web viewer's HTTP server.
GRPC_PORT = 9876
WEB_PORT = 9090
#: Seconds a viewer is given to end after SIGTERM before it is killed.
END_TIMEOUT = 5.0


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


def viewer_environment(base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a viewer qdmod starts: ``base`` with Rerun's analytics off.

    ``base`` defaults to ``os.environ``. rerun-sdk 0.41's viewer and CLI collect no
    analytics (and write no analytics files under the home directory) when ``CI`` is
    set; it has no ``RERUN_ANALYTICS`` variable. So ``CI=1`` is added unless ``CI`` is
    set already or the user opted in with ``FORCE_RERUN_ANALYTICS``, which Rerun
    honours over ``CI``. To turn them off for every ``rerun`` you start yourself too:
    ``rerun analytics disable``.
    """
    env = dict(os.environ if base is None else base)
    if "FORCE_RERUN_ANALYTICS" not in env:
        env.setdefault("CI", "1")
    return env


def free_port(bind: str = DEFAULT_BIND) -> int:
    """A TCP port nothing listens on at ``bind`` now (chosen by the system)."""
    host = "127.0.0.1" if bind in _EVERY_INTERFACE else bind
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.bind((host, 0))
        return int(probe.getsockname()[1])


def _port_for(what: str, port: int, bind: str, say: Callable[[str], None]) -> int:
    """``port`` if free at ``bind``, else a free port, said in one line."""
    if not _listening(local_address(bind), port):
        return port
    fresh = free_port(bind)
    say(f"qdmod: port {port} ({what}) is taken, perhaps by a Rerun viewer left running; "
        f"this viewer uses port {fresh}")
    return fresh


def spawn_viewer(port: int, bind: str = DEFAULT_BIND, timeout: float = 30.0) -> str:
    """Starts a native Rerun viewer listening on ``bind:port``; its gRPC proxy URL.

    What ``rerun.spawn`` does, but on ``bind`` (``rerun.spawn`` has no such parameter and
    its viewer listens on every interface), with analytics off
    (:func:`viewer_environment`). A viewer already listening on the port is used as it
    is (``qdmod run --rerun`` streams into the viewer of an earlier run); one started
    here runs on after the run, for you to look at, and is yours to close.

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
        env={**viewer_environment(), "RERUN_APP_ONLY": "true"})  # as rerun.spawn sets it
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
    """The ``rerun`` viewer binary as a command.

    ``RERUN_CLI_PATH`` if set (as Rerun's own wrapper reads it), else the binary that
    rerun-sdk ships (``rerun_cli/rerun``), else ``rerun`` on PATH or beside this Python,
    else ``python -m rerun``. The binary comes first because the ``rerun`` on PATH is
    usually rerun-sdk's Python wrapper, which starts the binary as a child and leaves it
    running when the wrapper is killed.
    """
    if os.environ.get("RERUN_CLI_PATH"):
        return [os.environ["RERUN_CLI_PATH"]]
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        binary = Path(spec.origin).with_name("rerun.exe" if sys.platform == "win32" else "rerun")
        if binary.is_file():
            return [str(binary)]
    found = shutil.which("rerun")
    if found:
        return [found]
    beside = Path(sys.executable).with_name("rerun")
    if beside.exists():
        return [str(beside)]
    return [sys.executable, "-m", "rerun"]


def _die_with_parent() -> None:
    """In the child before ``exec``: SIGTERM when the parent dies (Linux only)."""
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(Exception):
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    os.setsid()


class _Stopped(Exception):
    """``qdmod view`` got SIGTERM or SIGHUP."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


@contextlib.contextmanager
def _stop_on_signals() -> Iterator[None]:
    """SIGTERM and SIGHUP raise :class:`_Stopped` inside (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum: int, frame: FrameType | None) -> None:
        raise _Stopped(signum)

    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def end_process_group(process: subprocess.Popen[bytes], timeout: float = END_TIMEOUT) -> None:
    """Ends ``process`` and every process of its group (``process`` leads its own).

    SIGTERM to the group, then SIGKILL to what is left after ``timeout`` seconds. The
    leader is reaped; group members it left behind are signalled too.
    """
    def signal_group(sig: int) -> None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(process.pid, sig)

    if process.returncode is None:  # not reaped: the group id cannot be reused yet
        signal_group(signal.SIGTERM)
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            signal_group(signal.SIGKILL)
            process.wait()


def _wait_unreaped(process: subprocess.Popen[bytes]) -> None:
    """Waits until ``process`` exits, leaving it unreaped where the system allows it.

    So its group can still be signalled safely afterwards (the id is not reused yet).
    """
    if hasattr(os, "waitid"):
        while True:
            try:
                os.waitid(os.P_PID, process.pid, os.WEXITED | os.WNOWAIT)
                return
            except InterruptedError:
                continue
            except ChildProcessError:
                return
    process.wait()


def open_viewer(path: str | Path, web: bool = False, wait: bool = True,
                bind: str = DEFAULT_BIND, port: int = GRPC_PORT, web_port: int = WEB_PORT,
                say: Callable[[str], None] | None = None) -> int:
    """Opens a recording (see :func:`find_recording`) in the Rerun viewer.

    Parameters
    ----------
    path : str or Path
        A run directory or an ``.rrd`` file.
    web : bool
        Serve the web viewer (``rerun FILE --web-viewer``) instead of the native one.
    wait : bool
        Wait until the viewer exits and return its exit status, ending the viewer (its
        whole process group) on the way out: when this returns, on Ctrl-C
        (KeyboardInterrupt, raised on), and on SIGTERM or SIGHUP (then the status is
        128 + the signal). Otherwise return 0 at once, the viewer running on in a
        session of its own.
    bind : str
        The address the viewer's servers listen on (``rerun --bind``): its gRPC server
        (``port``, native and web) and the web viewer's HTTP server (``web_port``).
        Default 127.0.0.1, this machine only; ``0.0.0.0`` for every interface.
    port, web_port : int
        Ports of the gRPC server and of the web viewer (Rerun's defaults 9876 and 9090).
        One already taken is replaced by a free one, and ``say`` tells which: the
        recording is never sent into a viewer that is already running there.
    say : callable, optional
        Where the one-line notes go (default: printed on standard error).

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
    if say is None:
        def say(line: str) -> None:
            print(line, file=sys.stderr, flush=True)
    port = _port_for("Rerun gRPC server", port, bind, say)
    command = [*rerun_command(), str(recording), "--bind", bind, "--port", str(port)]
    if web:
        web_port = _port_for("web viewer", web_port, bind, say)
        command += ["--web-viewer", "--web-viewer-port", str(web_port)]
    env = viewer_environment()
    if not wait:
        subprocess.Popen(command, start_new_session=True, stdin=subprocess.DEVNULL, env=env)
        return 0
    with _stop_on_signals():
        viewer = subprocess.Popen(command, stdin=subprocess.DEVNULL, env=env,
                                  preexec_fn=_die_with_parent)
        try:
            _wait_unreaped(viewer)
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(viewer.pid, signal.SIGTERM)  # what the viewer left behind
            return viewer.wait()
        except _Stopped as stopped:
            return 128 + stopped.signum
        finally:
            end_process_group(viewer)
