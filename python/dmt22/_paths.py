"""The one way dmt22 opens a file that is not an event recording (docs/design.md, Bad input).

Event recordings go through :func:`dmt22.io.open`; everything else dmt22 reads (labels,
``corpus.json``, run folders' JSON, models, cache entries, origin columns) goes through
:func:`open_input`, :func:`read_input` or :func:`load_npy` here:

- only regular files: a FIFO, socket, device or folder is refused with ``BadFileError`` at
  once (the file is opened with ``O_NONBLOCK`` and checked with ``fstat`` on that one open, so
  a FIFO can neither make it wait nor be swapped in after a check); asking whether a file is
  there yet (a fold's ``predictions.npz``) refuses the same (:func:`is_regular`);
- inside a root when one is given (a corpus, a run folder): no absolute path, no ``..``, no
  symlink that leads out (:func:`inside`); a run folder's files are named by plain names
  (a fold, ``best.pt``: :func:`plain_name`, :func:`inside_names`);
- a name that is UTF-8 text (:func:`dmt22.errors.utf8_name`; event recordings: ``io.open``);
- inputs that are counted (runs pooled, recordings scored) each given once (:func:`each_once`:
  by resolved path, so two spellings or a link are one input);
- sizes checked against a limit before anything is read (``LimitError``).

Writers that write into a folder under a root (training's fold folders, a grid's run
folders) take it from :func:`real_folder`: every component under the root a real folder,
never a symlink, so a planted link is never written through.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import io
import os
import stat
import tokenize
from pathlib import Path
from typing import IO, Any, BinaryIO

import numpy as np

from dmt22.errors import BadFileError, Dmt22Error, LimitError, utf8_name


def require_regular(path: str | os.PathLike[str]) -> Path:
    """Return `path` as a Path; raise BadFileError unless it is a regular file (or folder).

    A missing file is left to ``open`` (FileNotFoundError names it). Symlinks are followed.
    A name that is not UTF-8 is refused (:func:`dmt22.errors.utf8_name`), here as everywhere.
    """
    p = Path(utf8_name(path))
    try:
        mode = os.stat(p).st_mode
    except FileNotFoundError:
        return p
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        raise BadFileError(
            f"{p}: not a regular file (a FIFO, socket or device); give a file", path=str(p)
        )
    return p


def is_regular(path: str | os.PathLike[str]) -> bool:
    """Whether a regular file is at `path` (symlinks followed): False when nothing is there.

    Raise BadFileError when something else is there (a FIFO, socket, device or folder):
    a run's ``predictions.npz`` or ``last.pt`` that is one is a bad run folder, not a fold
    that is not finished yet. Reading the file still goes through :func:`open_input`.
    """
    p = Path(utf8_name(path))
    try:
        mode = os.stat(p).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return False
    if not stat.S_ISREG(mode):
        kind = "a folder" if stat.S_ISDIR(mode) else "a FIFO, socket or device"
        raise BadFileError(f"{p}: not a regular file ({kind}); give a file", path=str(p))
    return True


def inside(root: str | os.PathLike[str], relative: str | os.PathLike[str]) -> Path:
    """Return ``root / relative``; raise BadFileError unless it stays inside `root`.

    Refused: an absolute path, a ``..`` component, a backslash or NUL, and a path whose
    symlinks (followed) lead outside the real `root`.
    """
    base = Path(utf8_name(root))
    text = utf8_name(relative)
    p = Path(text)
    if not text or p.is_absolute() or ".." in p.parts or "\\" in text or "\x00" in text:
        raise BadFileError(
            f"{base}: {text!r:.80} is not a relative path inside it (no absolute paths, no '..')",
            path=str(base),
        )
    full = (base / p).resolve()
    if not full.is_relative_to(base.resolve()):
        raise BadFileError(
            f"{base}: {text!r:.80} leads outside it (a symlink to {full})", path=str(base / p)
        )
    return base / p


def each_once(paths: Any, what: str) -> None:
    """Raise Dmt22Error when two of `paths` are one file or folder (two spellings, a link).

    `what` names them in the message ("run", "recording"). An input given twice would be
    counted twice (a run pooled twice, a recording scored twice).
    """
    seen: dict[Path, Path] = {}
    for raw in paths:
        p = Path(raw)
        real = p.resolve()
        if real in seen:
            same = "given twice" if p == seen[real] else f"the same as {seen[real]}"
            raise Dmt22Error(f"{what} {p} is {same}; give each {what} once")
        seen[real] = p


def plain_name(name: str, where: str | os.PathLike[str]) -> str:
    """Return `name` when it is one plain file or folder name; raise BadFileError if not.

    Refused: an empty name, ``.``, ``..``, a ``/`` or backslash, a NUL. `where` (the file
    that gave the name, or the folder it is looked up in) is named in the error.
    """
    if not isinstance(name, str) or name in ("", ".", "..") or any(c in name for c in "/\\\x00"):
        raise BadFileError(
            f"{where}: {name!r:.80} is not a plain name inside the folder (no '/', no '..')",
            path=os.fspath(where),
        )
    return name


def inside_names(root: str | os.PathLike[str], *names: str) -> Path:
    """Return ``root / names[0] / ...`` for reading: plain names, inside `root` (:func:`inside`).

    A run folder's files (``run.json``, a fold's ``best.pt``) are found this way.
    """
    return inside(root, Path(*(plain_name(n, root) for n in names)))


def real_folder(root: str | os.PathLike[str], *names: str, create: bool = False) -> Path:
    """Return ``root / names[0] / ...``, a folder to write in; raise BadFileError if it is not one.

    Every component under `root` must be a plain name (:func:`plain_name`) and, where it
    exists, a real folder (``lstat``: a symlink, even one to a folder, is refused, as is a
    file). Missing components are made (``mkdir``) when `create`, else left missing.
    """
    p = Path(utf8_name(root))
    for name in names:
        p = p / plain_name(name, root)
        if create:
            with contextlib.suppress(FileExistsError):
                os.mkdir(p)
        try:
            mode = os.lstat(p).st_mode
        except FileNotFoundError:
            continue
        if not stat.S_ISDIR(mode):
            kind = "a symlink" if stat.S_ISLNK(mode) else "not a folder"
            raise BadFileError(
                f"{p}: {kind}, not a folder of {root} to write in; remove it", path=str(p)
            )
    return p


def open_input(
    path: str | os.PathLike[str],
    *,
    root: str | os.PathLike[str] | None = None,
    max_bytes: int | None = None,
) -> BinaryIO:
    """Open `path` for binary reading: a regular file only, inside `root` when given.

    `max_bytes`: refuse (LimitError) a file larger than this. A missing file raises
    FileNotFoundError; anything that is not a regular file, BadFileError.
    """
    p = inside(root, path) if root is not None else Path(utf8_name(path))
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        if e.errno != errno.ENXIO:  # ENXIO: a socket (or a device with nothing behind it)
            raise
        raise BadFileError(
            f"{p}: not a regular file (a socket or device); give a file", path=str(p)
        ) from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = "a folder" if stat.S_ISDIR(st.st_mode) else "a FIFO, socket or device"
            raise BadFileError(f"{p}: not a regular file ({kind}); give a file", path=str(p))
        if max_bytes is not None and st.st_size > max_bytes:
            raise LimitError(
                f"{p}: {st.st_size} bytes, more than the {max_bytes} read",
                what=str(p),
                size=st.st_size,
                limit=max_bytes,
            )
        fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) & ~os.O_NONBLOCK)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_input(
    path: str | os.PathLike[str],
    max_bytes: int,
    *,
    root: str | os.PathLike[str] | None = None,
) -> bytes:
    """Return the bytes of `path`, opened as :func:`open_input` opens it (at most `max_bytes`)."""
    with open_input(path, root=root, max_bytes=max_bytes) as f:
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:  # it grew while read
        raise LimitError(
            f"{path}: more than the {max_bytes} bytes read",
            what=str(path),
            size=len(data),
            limit=max_bytes,
        )
    return data


def npy_header(f: IO[bytes]) -> tuple[tuple[int, ...], bool, np.dtype[Any]]:
    """Read an npy header from `f`: (shape, fortran order, dtype); raise ValueError if bad.

    numpy parses the header's dict with Python's tokenizer, which raises SyntaxError,
    tokenize.TokenError and others on hostile bytes; they all become ValueError here (the
    callers name the file). Versions 1.0 and 2.0 only; no object dtypes.
    """
    try:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise ValueError(f"npy version {version} is not read (1.0 and 2.0 are)")
    except (ValueError, SyntaxError, tokenize.TokenError, TypeError, KeyError, IndexError) as e:
        raise ValueError(str(e) or type(e).__name__) from None
    if dtype.hasobject:
        raise ValueError("object arrays are not read")
    return tuple(int(n) for n in shape), bool(fortran), dtype


def load_npy(
    path: str | os.PathLike[str],
    *,
    root: str | os.PathLike[str] | None = None,
    max_bytes: int = 1 << 30,
    mmap: bool = False,
) -> np.ndarray[Any, Any]:
    """Read one ``.npy`` array (no pickles) as :func:`open_input` opens it.

    A file that is empty, cut short or not npy raises BadFileError naming it. With `mmap`,
    the array is memory-mapped read-only from the same open file (an empty array is read).
    """
    with open_input(path, root=root, max_bytes=max_bytes) as f:
        try:
            shape, fortran, dtype = npy_header(f)
            n = 1
            for s in shape:
                n *= s
            size = os.fstat(f.fileno()).st_size
            if n * dtype.itemsize > size - f.tell():
                raise ValueError(
                    f"its header claims {shape} {dtype}, more than its {size} bytes hold"
                )
            if mmap and n:
                out: np.ndarray[Any, Any] = np.memmap(
                    f,
                    dtype=dtype,
                    mode="r",
                    shape=shape,
                    order="F" if fortran else "C",
                    offset=f.tell(),
                )
                return out
            f.seek(0)
            return np.load(f, allow_pickle=False)  # type: ignore[no-any-return]
        except (ValueError, EOFError, OSError, io.UnsupportedOperation) as e:
            raise BadFileError(f"{path}: not a readable npy file ({e})", path=str(path)) from None
