"""One writer per folder: a run folder, a sweep folder or a dataset's run folder is written by one process at a time.

`folder_lock(FOLDER)` takes an exclusive, non-blocking POSIX record lock (fcntl.lockf) on FOLDER/.unified.lock
and writes the holder's pid and command into it. The kernel drops the lock when the process dies, so a SIGKILL
leaves no stale lock; a forked child (a collector worker) does not hold it. A second writer gets one line naming
the holder (the file's text is only shown, never trusted). The same process may take the lock again (a run, then
its dataset): a count, not a second open, since closing any descriptor of the file would drop a POSIX lock.
Hand-written: neither TorchRL, Hydra nor optuna locks a folder.
"""

from __future__ import annotations

import errno
import fcntl
import os
import sys
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Optional

from unified.common.errors import UserError, one_line

LOCK_FILE = ".unified.lock"
_BUSY = (errno.EACCES, errno.EAGAIN)
_UNSUPPORTED = (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS)  # e.g. NFS without a lock daemon
_HELD: dict[tuple[int, int], "FolderLock"] = {}  # (device, inode) of a folder -> this process's lock on it
_GUARD = threading.Lock()


class FolderLock:
    """This process's hold on one folder's lock file; `release` once per `acquire`."""

    def __init__(self, folder: Path, key: tuple[int, int], fd: Optional[int], created: bool):
        self.folder, self.key, self.fd, self.created = folder, key, fd, created
        self.count, self.pid = 1, os.getpid()

    def release(self) -> None:
        if os.getpid() != self.pid:  # a forked child: the lock is its parent's
            return
        with _GUARD:
            self.count -= 1
            if self.count > 0:
                return
            _HELD.pop(self.key, None)
            fd, self.fd = self.fd, None
            if fd is None:
                return
            try:  # removed while still held: a process that opened the old file sees it gone and tries again
                if _same_file(fd, self.folder / LOCK_FILE):
                    os.unlink(self.folder / LOCK_FILE)
            except OSError:
                pass
            finally:
                os.close(fd)
        if self.created:  # a folder this lock made and nothing else used: gone again
            try:
                self.folder.rmdir()
            except OSError:
                pass


def _same_file(fd: int, path: Path) -> bool:
    try:
        here, there = os.fstat(fd), os.stat(path, follow_symlinks=False)
    except OSError:
        return False
    return (here.st_dev, here.st_ino) == (there.st_dev, there.st_ino)


def holder(text: bytes) -> str:
    """'process PID (COMMAND)' from a lock file's bytes; anything else there is shown as unknown."""
    first = text.decode("utf-8", errors="replace").split("\n", 1)[0]
    pid, _, command = first.partition(" ")
    if not (pid.isascii() and pid.isdigit() and len(pid) <= 10):
        return "another process"
    command = one_line("".join(c if c.isprintable() else "?" for c in command), 120)
    return f"process {int(pid)}{f' ({command})' if command else ''}"


def acquire(folder: Path, key: str = "hydra.run.dir") -> FolderLock:
    """This process's exclusive lock on `folder` (made if missing); a UserError naming the holder when another
    process has it. `key`: the option that picks the folder, for the fix."""
    folder = Path(folder)
    created = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    st = os.stat(folder)
    ident = (st.st_dev, st.st_ino)
    with _GUARD:
        held = _HELD.get(ident)
        if held is not None and held.pid == os.getpid():
            held.count += 1
            return held
        fd = _lock_file(folder, key)
        lock = FolderLock(folder, ident, fd, created)
        _HELD[ident] = lock
        return lock


def _lock_file(folder: Path, key: str) -> Optional[int]:
    path = folder / LOCK_FILE
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
        except OSError as err:
            if err.errno == errno.ELOOP:
                raise UserError(
                    f"{path} is a symbolic link, not unified's lock file; remove it, then run the command again"
                ) from None
            raise
        try:
            fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            text = b""
            if err.errno in _BUSY:
                try:
                    text = os.pread(fd, 4096, 0)
                except OSError:
                    pass
            os.close(fd)  # this process holds no lock on the file (_HELD): closing drops nothing
            if err.errno in _UNSUPPORTED:
                print(
                    f"unified-run: warning: {folder} cannot be locked ({err.strerror}): nothing stops a second "
                    "process from writing into it meanwhile",
                    file=sys.stderr,
                )
                return None
            if err.errno not in _BUSY:
                raise
            raise UserError(
                f"{folder} is in use by {holder(text)}; wait for it to finish or stop it, or choose another {key}"
            ) from None
        if _same_file(fd, path):
            break
        os.close(fd)  # the holder removed the file as it let go: lock the one there now
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()} {' '.join(sys.argv)}\n".encode("utf-8", errors="replace"), 0)
    except OSError:  # e.g. a full disk: the lock holds without its note
        pass
    return fd


@contextmanager
def folder_lock(folder: Path, key: str = "hydra.run.dir") -> Iterator[FolderLock]:
    """`acquire` for the length of a `with` block."""
    lock = acquire(folder, key)
    try:
        yield lock
    finally:
        lock.release()
