"""Atomic file output: write to a temporary sibling, rename into place only when complete.

A crash, a full disk or an exception never leaves a half-written file where a good one was. The
``semtrack`` command turns SIGTERM into an exception, so a terminated run removes its temporary
files too (``AtomicOutput.__exit__``, and ``remove_temporaries`` for any not yet discarded).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from types import TracebackType
from typing import Literal

#: Temporary files of the AtomicOutputs neither committed nor discarded yet, in this process.
_PENDING: set[str] = set()


def remove_temporaries() -> int:
    """Remove every temporary file of this process's unfinished AtomicOutputs (after a SIGTERM);
    returns how many were removed. The targets are left as they were."""
    removed = 0
    for tmp in list(_PENDING):
        _PENDING.discard(tmp)
        try:
            os.unlink(tmp)
            removed += 1
        except FileNotFoundError:
            pass
    return removed


def forget_temporaries() -> None:
    """Forget (without removing) the temporary files listed so far: a forked worker's copy of
    its parent's list, whose files are the parent's to remove."""
    _PENDING.clear()


class AtomicOutput:
    """A binary file written to a temporary sibling and renamed into place by ``commit``.
    ``discard`` (or an exception inside ``with``) removes the temporary file; the target is never
    touched unless the write completed."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, self.tmp = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp", dir=self.path.parent)
        _PENDING.add(self.tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(self.tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual permissions
        self.stream = os.fdopen(fd, "w+b")

    def commit(self) -> Path:
        try:
            self.stream.flush()
            os.fsync(self.stream.fileno())
            self.stream.close()
            os.replace(self.tmp, self.path)
            _PENDING.discard(self.tmp)
        except BaseException:
            self.discard()
            raise
        return self.path

    def discard(self) -> None:
        try:
            self.stream.close()
        finally:
            _PENDING.discard(self.tmp)
            if os.path.exists(self.tmp):
                os.unlink(self.tmp)

    def __enter__(self) -> AtomicOutput:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> Literal[False]:
        if exc_type is None:
            self.commit()
        else:
            self.discard()
        return False


def write_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write bytes to ``path`` atomically."""
    with AtomicOutput(path) as out:
        out.stream.write(data)
    return Path(path)
