"""Is an .rrd file whole? rerun writes on a thread of its own and never tells the caller.

rerun-sdk's FileSink (0.46.1, as 0.41) writes from a background thread; a failed write (a full
disk, a quota, `ulimit -f`) reaches only rerun's log with its OS error, so the Python side would
report success for a truncated file (a flush at most raises "File-writer thread shut down
prematurely", without the cause). A finished recording ends with the footer rerun writes last, when the sink
is finalized or disconnected (`RRF2FOOT` within the last bytes): every recording orepass
writes is checked for it before it is renamed into place.
"""

from __future__ import annotations

import os
from pathlib import Path

FOOTER_MAGIC, FOOTER_TAIL = b"RRF2FOOT", 64


def rrd_problem(path: Path, flush_error: str | None = None) -> str | None:
    """Why the .rrd at `path` is not a whole recording, or None if it is."""
    path = Path(path)
    try:
        size = path.stat().st_size
        with path.open("rb") as fh:
            fh.seek(max(0, size - FOOTER_TAIL))
            tail = fh.read()
    except OSError as exc:
        return f"cannot be read back ({exc.strerror or exc})"
    if FOOTER_MAGIC in tail:
        return None
    why = f"; rerun: {flush_error}" if flush_error else ""
    return f"incomplete: {size} bytes without rerun's footer ({likely_cause(path, size)}){why}"


def likely_cause(path: Path, size: int) -> str:
    """The likely reason a file stopped at `size` bytes, told from outside (rerun's thread
    keeps the OS error to its log): this process's file-size limit, a full disk, or either."""
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
        if soft != resource.RLIM_INFINITY and size >= soft:
            return f"File too large: the file-size limit (ulimit -f) is {soft} bytes"
    except (ImportError, OSError, ValueError):
        pass
    try:
        st = os.statvfs(path.parent)
        if st.f_bavail * st.f_frsize < 1 << 20:
            return "No space left on device"
    except (AttributeError, OSError):
        pass
    return "a full disk, a quota or a file-size limit?"


def flush_file_sink(rec) -> None:
    """Flush a stream whose only sink is a file. A failed write makes rerun raise here
    ("File-writer thread shut down prematurely") without the OS error; the footer check of
    `rrd_problem`, which the caller's atomic_path runs next, names it and keeps the earlier
    file, so the exception itself carries nothing more."""
    try:
        rec.flush()
    except RuntimeError:
        pass
