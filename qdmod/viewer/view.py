"""Opening saved recordings: ``qdmod view RUN_DIR``."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

#: File name of a run directory's recording (``qdmod run --out DIR --rerun...``).
RECORDING_NAME = "recording.rrd"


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
        raise FileNotFoundError(f"no run directory or recording {path}")
    if (path / RECORDING_NAME).is_file():
        return path / RECORDING_NAME
    found = sorted(path.glob("*.rrd"), key=lambda p: p.stat().st_mtime)
    if not found:
        raise FileNotFoundError(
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


def open_viewer(path: str | Path, web: bool = False, wait: bool = True) -> int:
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
    """
    command = [*rerun_command(), str(find_recording(path))]
    if web:
        command.append("--web-viewer")
    if not wait:
        subprocess.Popen(command, start_new_session=True)
        return 0
    return subprocess.call(command)
