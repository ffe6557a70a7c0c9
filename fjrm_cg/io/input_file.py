"""Reading a user's input file (a scenario's TOML, its reference CSV, its URDF) so that no
path can hang or exhaust a run (docs/reliability.md "Faults tried").

:func:`read_input_file` opens the path without blocking (``O_NONBLOCK``: opening a FIFO for
reading waits for a writer otherwise, which hung ``simulate`` on a FIFO given as the CSV or
the URDF), takes it only if ``fstat`` of the opened file says it is a regular file (a FIFO, a
device such as /dev/zero, a directory or a socket is refused by what it is), refuses a file
larger than its cap before reading a byte, and reads at most the cap plus one byte (a file
that grows while it is read is refused too).  Every refusal is one
:class:`~symbolic.ParameterError` naming the file and what was expected; the file's content
is never quoted (a credentials file given by mistake must not reach a log).
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from symbolic import ParameterError

__all__ = ["read_input_file", "UTF8_BOM"]

#: The UTF-8 byte order mark spreadsheet exports and some editors write first.
UTF8_BOM = b"\xef\xbb\xbf"

#: What a file that is not regular is, by its ``st_mode`` (for the message).
_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def read_input_file(path: Path | str, *, what: str, max_bytes: int, where: str | None = None) -> bytes:
    """The bytes of the regular file ``path``, at most ``max_bytes`` of them.

    Parameters
    ----------
    path : the file.
    what : what the file should be, for the messages (``"a URDF file"``).
    max_bytes : the largest size accepted [bytes].
    where : what the message starts with (default the path).

    Raises
    ------
    ParameterError
        One line: no such file, not a regular file (which kind it is), larger than
        ``max_bytes``, or unreadable (the OS's reason).
    """
    p = Path(path)
    head = where if where is not None else str(p)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise ParameterError(f"{head}: file does not exist, expected {what}") from None
    except OSError as exc:
        if exc.errno in (errno.ENXIO, errno.EISDIR):      # a socket; a directory on some systems
            raise ParameterError(f"{head}: not a regular file, expected {what}") from None
        raise ParameterError(f"{head}: cannot be read ({exc.strerror}), expected {what}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            if stat.S_ISDIR(info.st_mode):
                raise ParameterError(f"{head}: is a directory, expected {what}")
            kind = next((name for test, name in _KINDS if test(info.st_mode)), "something else")
            raise ParameterError(f"{head}: is {kind}, not a regular file; expected {what}")
        if info.st_size > max_bytes:
            raise ParameterError(f"{head}: {info.st_size:,} bytes, larger than the {max_bytes:,} accepted for {what}")
        chunks, size = [], 0
        while size <= max_bytes:
            chunk = os.read(fd, min(1 << 20, max_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise ParameterError(f"{head}: cannot be read ({exc.strerror}), expected {what}") from None
    finally:
        os.close(fd)
    if size > max_bytes:
        raise ParameterError(f"{head}: grew past the {max_bytes:,} bytes accepted for {what} while it was read")
    return b"".join(chunks)
