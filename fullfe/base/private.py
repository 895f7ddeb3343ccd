"""Folders private to the user: where compiled code is kept and read back.

A compilation cache holds programs that JAX runs, and the reduced model's exported solves
(:mod:`rom.reduced.export`) are loaded from it: a folder that another local user can write is a way
to plant code, or wrong answers, in this user's processes. So such a folder is used only when
it is a real folder (no symlink), owned by this user and not writable by anyone else, as
``ssh`` asks of ``~/.ssh`` and ``git`` of a repository it works in; one of ours that others
may only read (an older version made them 0755) is closed to 0700. A folder this module
creates is made with mode 0700, whatever the umask.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path


class UnsafeFolder(ValueError):
    """A folder that is a symlink, owned by another user, or open to others."""


def unsafe(path: Path) -> str | None:
    """Why ``path`` (an existing folder) may not hold compiled code, or None when it may."""
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        return "it is a symbolic link"
    if not stat.S_ISDIR(st.st_mode):
        return "it is not a folder"
    if st.st_uid != os.getuid():
        return f"it is owned by uid {st.st_uid}, not by this user (uid {os.getuid()})"
    if st.st_mode & 0o022:
        return (f"its mode {stat.S_IMODE(st.st_mode):04o} lets other users write in it (it "
                f"must be 0700)")
    return None


def private_folder(path: str | Path) -> Path:
    """``path``, created with mode 0700 (and its missing parents) if it does not exist;
    :class:`UnsafeFolder` naming the reason when it is not private to this user."""
    path = Path(path)
    if not os.path.lexists(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.mkdir(path, 0o700)
        except FileExistsError:  # made meanwhile by another process: checked below
            pass
        else:
            os.chmod(path, 0o700)  # the umask may have taken bits away, never added: exact
    why = unsafe(path)
    if why is not None:
        raise UnsafeFolder(f"'{path}' is not used for compiled code: {why}. A cache folder "
                           f"is trusted like code: use one of your own (PENNATE_JAX_CACHE)")
    if stat.S_IMODE(os.lstat(path).st_mode) != 0o700:
        os.chmod(path, 0o700)  # ours, and only readable by others (an older version's 0755)
    return path


def user_tag() -> str:
    """``u<uid>``: names a per-user folder in a shared temporary folder."""
    return f"u{os.getuid()}"
