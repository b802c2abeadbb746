"""Output files that a reader never sees half-written, and output directories without stale ones.

Every result file (result.json, compare.json, a recording, a measurement file, a cached run,
the validation report) is written under a temporary name beside its final one and renamed
when complete: `os.replace` is atomic on one file system. A recording cut short by Ctrl-C or an
error keeps its temporary name (`.partial`), valid up to where it stopped; any other temporary
file is removed.

Symbolic links in an output folder are never written through: the temporary file is created
new (O_CREAT | O_EXCL | O_NOFOLLOW) after whatever sat at its name is unlinked (unlinking a link
removes the link, not its target), and `os.replace` replaces a link at the final name instead
of following it. A link named `result.json` or `result.json.tmp` that points at a file outside
therefore leaves that file as it was.
"""

from __future__ import annotations

import json
import math
import os
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

from ..errors import InputError, OutputError


def json_safe(x):
    """JSON has no inf or nan: write null (e.g. the settle ratio of a run interrupted early)."""
    if hasattr(x, "tolist"):                  # numpy scalars and arrays
        x = x.tolist()
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def json_text(data) -> str:
    return json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n"


_FRESH = (os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
          | getattr(os, "O_CLOEXEC", 0))


def create_fresh(tmp: Path) -> int:
    """Open `tmp` as a new, empty regular file of this process (a file descriptor). Whatever
    is at that name (a stale temporary file, a planted link) is unlinked first, and the open
    fails rather than follow a link put back in between."""
    for _ in range(3):
        try:
            return os.open(tmp, _FRESH, 0o666)
        except FileExistsError:
            if tmp.is_dir() and not tmp.is_symlink():
                raise
            tmp.unlink(missing_ok=True)
    return os.open(tmp, _FRESH, 0o666)


@contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp", *, keep_partial: bool = False,
                verify: Callable[[Path], str | None] | None = None) -> Iterator[Path]:
    """Yields the temporary name to write (already created, empty, a regular file: never a
    link); it becomes `path` when the block ends. On an error or Ctrl-C it is removed, or kept
    (`keep_partial`: a recording valid so far) and the error goes on.

    `verify(tmp)` returns why the written file is not whole (rrd_whole.rrd_problem: a
    recording whose writer thread failed silently), or None: a file it rejects is removed
    (truncated, of no use, and it holds the space) and never renamed over `path`; the block
    ends in an OutputError (exit 74)."""
    path = Path(path)
    tmp = path.with_name(path.name + suffix)
    os.close(create_fresh(tmp))
    try:
        yield tmp
        problem = verify(tmp) if verify else None
        if problem:
            tmp.unlink(missing_ok=True)
            raise OutputError(path, f"{problem}; removed, not renamed into place")
        os.replace(tmp, path)
    except BaseException:
        if not keep_partial:
            tmp.unlink(missing_ok=True)
        raise


def write_temp(path: str | Path, data: bytes, suffix: str = ".tmp") -> Path:
    """`data` in a fresh temporary file beside `path`, not yet renamed over it: for results
    that must appear together (recorded_run renames the recording and result.json only once
    both are whole). A failed write (a full disk, `ulimit -f`) removes it and goes on."""
    path = Path(path)
    tmp = path.with_name(path.name + suffix)
    fd = create_fresh(tmp)
    try:
        with os.fdopen(fd, "wb") as fh:        # the descriptor just made: no name looked up
            fh.write(data)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def write_bytes_atomic(path: str | Path, data: bytes, suffix: str = ".tmp") -> None:
    tmp = write_temp(path, data, suffix)
    try:
        os.replace(tmp, path)                   # a link at `path` is replaced, not followed
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | Path, text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | Path, data) -> None:
    write_text_atomic(path, json_text(data))


def prepare_out_dir(out_dir: Path, *stale: str) -> Path:
    """Create the output directory and delete the named results of an earlier command there,
    so a stale one never passes for this one's; an unusable directory is an InputError."""
    from ..paths import check_path

    check_path(out_dir, "--out")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        for name in stale:
            (out_dir / name).unlink(missing_ok=True)
    except OSError as exc:
        raise InputError("", "--out", f"{out_dir}: cannot use as output directory "
                                      f"({exc.strerror or exc})") from None
    return out_dir
