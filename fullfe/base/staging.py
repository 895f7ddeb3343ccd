"""Staging folders: where a profile's files are written before the folder is renamed into place.

A staging folder is ``<fe>/.tmp-<profile>-<host>-<pid>``. The host name is in it because on a
cluster the output folder is shared by processes on several machines: a process id says
nothing about a process on another host, so a client may remove only the staging folders of
its own host whose process has died (a worker killed mid-write). Another host's folders are
left alone, alive or not; they are hidden, and the loaders skip them.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
from pathlib import Path

PREFIX = ".tmp-"


def host_tag() -> str:
    """This host's name as it appears in staging folders (characters other than letters,
    digits, ``.`` and ``_`` replaced by ``_``, so that the name stays one path component)."""
    return re.sub(r"[^A-Za-z0-9._]", "_", socket.gethostname()) or "localhost"


def staging_folder(folder: Path, pid: int | None = None) -> Path:
    """The staging folder of ``folder`` for this host and process."""
    folder = Path(folder)
    pid = os.getpid() if pid is None else pid
    return folder.parent / f"{PREFIX}{folder.name}-{host_tag()}-{pid}"


def _alive(pid: int) -> bool:
    """Whether process ``pid`` of this host still runs."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def stale_staging(fe: Path) -> list[Path]:
    """Staging folders under ``fe`` left by dead processes of this host."""
    pattern = re.compile(rf"^{re.escape(PREFIX)}.+-{re.escape(host_tag())}-(\d+)$")
    stale = []
    for path in Path(fe).glob(f"{PREFIX}*"):
        m = pattern.match(path.name)
        if m and path.is_dir() and not _alive(int(m.group(1))):
            stale.append(path)
    return stale


def remove_stale_staging(fe: Path) -> int:
    """Remove :func:`stale_staging` folders; returns how many."""
    stale = stale_staging(fe)
    for path in stale:
        shutil.rmtree(path, ignore_errors=True)
    return len(stale)
