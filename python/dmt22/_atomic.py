"""The one way dmt22 writes an output: atomically, never through a planted name or link.

An interrupted run never leaves a half-written file under the final name
(docs/design.md, Bad input):

- :func:`atomic_output` gives a binary file object. It writes to a temporary file made by
  ``mkstemp`` beside the target (``O_EXCL``, a random name, so never through a symlink or onto
  a file someone placed there) and renames it over the target on success; on any failure the
  temporary file is removed and the target is left as it was.
- :func:`atomic_path` is for tools that want a file name (imageio-ffmpeg, rerun): they write
  into a private folder made by ``mkdtemp`` beside the target, and the finished file is moved
  into place the same way.
- :func:`atomic_text` writes a whole string (``corpus.json``, reports).
- :func:`atomic_files` writes several files of one folder all or none (a report and the
  results and figures it describes): they are written into a private folder beside them and
  moved into place only when every one is finished, `last` (the report) last.

A target that is a FIFO or a character device (``-o /dev/null``, a pipe a reader holds open)
is not replaced by a regular file: it is written to as a stream, in order (a FIFO without a
reader is refused at once, never waited on). A socket, block device or folder at the target
is refused, and so is a name that is not UTF-8 (it could not be printed or reported). A symlink
at the target is replaced by the new file, never followed. The final
file keeps the permission bits of the regular file it replaces, else ``0o666 & ~umask``.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import io
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

from dmt22.errors import BadFileError, utf8_name

# mkstemp creates files readable by the owner only; the final file gets the usual
# 0o666 & ~umask, like any file the user creates. (Read once, at import.)
_UMASK = os.umask(0)
os.umask(_UMASK)


def _target_kind(target: Path) -> str:
    """Return what is at `target` now (not following a link): "none", "file" or "stream".

    Raises BadFileError for what is never written to: a folder, a socket, a block device, and
    for a name that is not UTF-8 (:func:`dmt22.errors.utf8_name`).
    """
    utf8_name(target)
    try:
        st = os.lstat(target)
    except FileNotFoundError:
        return "none"
    mode = st.st_mode
    if stat.S_ISREG(mode) or stat.S_ISLNK(mode):
        return "file"
    if stat.S_ISFIFO(mode) or stat.S_ISCHR(mode):
        return "stream"
    what = "a folder" if stat.S_ISDIR(mode) else "a socket or block device"
    raise BadFileError(f"{target}: is {what}, not a file to write; give a file name", str(target))


def is_stream(path: str | os.PathLike[str]) -> bool:
    """Return True when `path` is a FIFO or character device (written to as a stream).

    Writers that cannot write to a stream themselves (the core's AEDAT writers) write through
    :func:`atomic_path` then. A folder, socket or block device raises BadFileError.
    """
    return _target_kind(Path(path)) == "stream"


def _mode_for(target: Path) -> int:
    """Return the permission bits for `target`: those of the file it replaces, else the default.

    A link at `target` is replaced, not followed; a new file gets 0o666 & ~umask.
    """
    try:
        st = os.lstat(target)
    except FileNotFoundError:
        return 0o666 & ~_UMASK
    return stat.S_IMODE(st.st_mode) if stat.S_ISREG(st.st_mode) else 0o666 & ~_UMASK


def _open_stream(target: Path) -> BinaryIO:
    """Open a FIFO or character device at `target` for writing, without following a link.

    A FIFO nobody reads is refused (``O_NONBLOCK`` makes that open fail at once, ENXIO)
    instead of blocking; the descriptor is then made blocking for the writes.
    """
    flags = os.O_WRONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
    try:
        fd = os.open(target, flags)
    except OSError as e:
        if e.errno == errno.ENXIO:
            raise BadFileError(
                f"{target}: a FIFO that nobody reads; start its reader first", str(target)
            ) from None
        raise
    fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) & ~os.O_NONBLOCK)
    return io.BufferedWriter(_Stream(fd))


class _Stream(io.RawIOBase):
    """A FIFO or device, written in order and never seekable.

    ``/dev/null`` claims to be seekable but always tells 0, which breaks writers that seek
    back (zipfile, so ``np.savez``); refusing to seek sends them down their streaming path.
    It tells the bytes written so far, all a writer that only records offsets needs (the MCAP
    writer's chunk and summary offsets). It gives out no descriptor: numpy writes an array to
    a file with a descriptor by ``tofile``, which seeks that descriptor (``np.save`` to a FIFO
    failed after its header with "obtaining file position failed"); without one, numpy writes
    the same bytes by ``write``.
    """

    def __init__(self, fd: int) -> None:
        self._fd = fd
        self._written = 0  # bytes

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return False

    def tell(self) -> int:
        return self._written

    def write(self, b: Any) -> int:
        n = os.write(self._fd, b)
        self._written += n
        return n

    def fileno(self) -> int:
        raise io.UnsupportedOperation("a stream output is written by write() only")

    def close(self) -> None:
        if not self.closed:
            os.close(self._fd)
        super().close()


def _place(tmp: str, target: Path) -> None:
    """Move the finished temporary file `tmp` onto `target` (with its permission bits)."""
    os.chmod(tmp, _mode_for(target))
    os.replace(tmp, target)


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str]) -> Iterator[BinaryIO]:
    """Open `path` for binary writing, atomically; the file appears there only on success.

    On any exception nothing is left and `path` is as it was. A FIFO or character device at
    `path` is written to as a stream instead (see the module's docstring).
    """
    target = Path(path)
    if _target_kind(target) == "stream":
        with _open_stream(target) as f:
            yield f
        return
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        _place(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str = "") -> Iterator[Path]:
    """Give a fresh file name for a tool that writes by name; move its file to `path` after.

    The name lies in a private folder (``mkdtemp``, mode 0o700) beside `path` and ends in
    `suffix` (tools choose the format by it). On success the file the tool wrote is renamed to
    `path` (or copied into it when it is a FIFO or character device); on any exception, or
    when the tool wrote nothing, the folder is removed and `path` is left as it was.
    """
    target = Path(path)
    kind = _target_kind(target)
    folder = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent))
    try:
        written = folder / f"out{suffix}"
        yield written
        if not written.is_file() or written.is_symlink():
            raise BadFileError(f"{target}: the writer left no file", str(target))
        if kind == "stream":
            with open(written, "rb") as src, _open_stream(target) as dst:
                shutil.copyfileobj(src, dst)
        else:
            _place(os.fspath(written), target)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@contextlib.contextmanager
def atomic_files(folder: str | os.PathLike[str], last: tuple[str, ...] = ()) -> Iterator[Path]:
    """Give a private folder to write several files in; move them all into `folder` after.

    The files (plain files written in the given folder, each by the usual writers) appear in
    `folder` only when the block ends without an exception, the names in `last` after the
    others; on any exception none of them is placed and `folder` is left as it was. A FIFO or
    character device at a final name is written to as a stream, as :func:`atomic_output` does.
    """
    target = Path(folder)
    utf8_name(target)
    stage = Path(tempfile.mkdtemp(prefix=".dmt22-", suffix=".part", dir=target))
    try:
        yield stage
        names = sorted(
            os.listdir(stage), key=lambda n: (n in last, last.index(n) if n in last else 0)
        )
        kinds = {n: _target_kind(target / n) for n in names}
        for name in names:
            written = stage / name
            if written.is_symlink() or not written.is_file():
                raise BadFileError(f"{target / name}: the writer left no file", str(target / name))
        for name in names:
            if kinds[name] == "stream":
                with open(stage / name, "rb") as src, _open_stream(target / name) as dst:
                    shutil.copyfileobj(src, dst)
            else:
                _place(os.fspath(stage / name), target / name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def atomic_text(path: str | os.PathLike[str], text: str) -> None:
    """Write `text` (UTF-8) to `path` atomically, as :func:`atomic_output` does."""
    with atomic_output(path) as f:
        f.write(text.encode("utf-8"))
