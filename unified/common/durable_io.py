"""Files written to survive a crash: flushed to disk before they are renamed into place, and a full disk seen as
the OSError it is (ENOSPC / EDQUOT), naming the file, so that it becomes the one disk-full line."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional

import torch


def fsync_path(path: Path) -> None:
    """Flushes a file's or a folder's entries to disk (atomic writes: before and after the rename)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_synced(path: Path, text: str) -> None:
    """`text` into a new file at `path`, on disk when this returns."""
    with open(path, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())


def torch_save(obj, path: Path) -> None:
    """torch.save through a Python file, so that a full disk raises OSError(ENOSPC) naming `path`: torch's
    zip writer turns the file's OSError into an opaque RuntimeError ("enforce fail at inline_container.cc"),
    which keeps the OSError as its context; that OSError is raised instead."""
    with open(path, "wb") as fh:
        try:
            torch.save(obj, fh)
        except RuntimeError as err:
            cause = _os_error_inside(err)
            if cause is None:
                raise
            raise OSError(cause.errno, cause.strerror, str(path)) from None
        fh.flush()
        os.fsync(fh.fileno())


def _os_error_inside(err: BaseException) -> Optional[OSError]:
    """The OSError an exception was raised while handling (its __cause__ / __context__ chain), if any."""
    seen = set()
    while err is not None and id(err) not in seen:
        if isinstance(err, OSError) and err.errno is not None:
            return err
        seen.add(id(err))
        err = err.__cause__ or err.__context__
    return None
