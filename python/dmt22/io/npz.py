"""Reading ``.npz`` files that may be hostile: every member is checked before it is inflated.

``np.load`` inflates a member as soon as it is asked for, so a 1 MB file can become gigabytes
before any check. Here each member's size is first read from the zip directory, then its npy
header (dtype and shape) is read from the first bytes of the stream and checked against that
size and against `max_bytes` (all members together); only then is the array read, and the zip
reader never inflates past the size the directory gives.
"""

from __future__ import annotations

import lzma
import math
import struct
import zipfile
import zlib
from pathlib import Path
from typing import BinaryIO

import numpy as np

from dmt22 import _core
from dmt22._paths import npy_header
from dmt22.errors import BadFileError, LimitError

#: Most members read from one npz (a dmt22 recording has about seven).
MAX_MEMBERS = 1024


def read_npz(
    path: Path, max_bytes: int | None = None, *, file: BinaryIO | None = None
) -> dict[str, np.ndarray]:
    """Return the arrays of the npz at `path` (read from `file` when given), checked first.

    Raises BadFileError (not a zip, a member that is not a plain npy array, sizes that
    disagree, object arrays) and LimitError (members larger than `max_bytes` together,
    default ``_core.DEFAULT_MAX_BYTES``).
    """
    limit = int(_core.DEFAULT_MAX_BYTES) if max_bytes is None else max_bytes
    where = str(path)

    def bad(msg: str) -> BadFileError:
        return BadFileError(f"{where}: {msg}", path=where)

    try:
        zf = zipfile.ZipFile(path if file is None else file)
    except (
        zipfile.BadZipFile,
        OSError,
        ValueError,
        EOFError,
        NotImplementedError,  # a zip version or feature zipfile lacks
        struct.error,
        IndexError,
        KeyError,
        OverflowError,
    ) as e:
        raise bad(f"not a readable npz (zip) file ({e})") from None
    with zf:
        # (ZipInfo.is_dir fails on an empty name; an empty name is refused below)
        infos = [i for i in zf.infolist() if not i.filename.endswith("/")]
        if len(infos) > MAX_MEMBERS:
            raise bad(f"{len(infos)} members, more than the {MAX_MEMBERS} read")
        total = sum(i.file_size for i in infos)
        if total > limit:
            raise LimitError(
                f"{where}: its members inflate to {total} bytes, over the limit of {limit} "
                "bytes; pass a larger max_bytes to read it",
                what=f"{where}: npz members",
                size=total,
                limit=limit,
            )
        out: dict[str, np.ndarray] = {}
        for info in infos:
            name = info.filename.removesuffix(".npy")
            if not name:
                raise bad("a member without a name")
            try:
                with zf.open(info) as f:
                    shape, fortran, dtype = npy_header(f)
                    nbytes = math.prod(shape) * dtype.itemsize
                    if nbytes > info.file_size:
                        raise bad(
                            f"member {name!r}: its npy header claims {shape} {dtype} "
                            f"({nbytes} bytes) but the zip directory holds {info.file_size}"
                        )
                    flat = np.empty(math.prod(shape), dtype=dtype)
                    view, got = flat.data.cast("B"), 0
                    while got < nbytes:
                        piece = f.read(min(1 << 20, nbytes - got))
                        if not piece:
                            raise bad(f"member {name!r}: ends after {got} of {nbytes} bytes")
                        view[got : got + len(piece)] = piece
                        got += len(piece)
                    out[name] = flat.reshape(shape, order="F" if fortran else "C")
            except (
                zipfile.BadZipFile,
                OSError,
                EOFError,
                ValueError,
                NotImplementedError,  # a compression method zipfile lacks
                RuntimeError,  # an encrypted member ("password required")
                zlib.error,  # a damaged deflate stream
                lzma.LZMAError,  # a damaged LZMA stream
            ) as e:
                if isinstance(e, BadFileError):
                    raise
                raise bad(f"member {name!r}: {e}") from None
        return out
