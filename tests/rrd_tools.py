"""Reading an .rrd back with Rerun's own reader (`rerun.chunk.RrdReader`), for the tests."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr


class Rrd:
    """The chunks of one .rrd, by entity; rows of a component sorted by sim_time."""

    def __init__(self, path: Path):
        self.reader = rr.chunk.RrdReader(path)
        self.chunks = defaultdict(list)
        for c in self.reader.stream().to_chunks():
            self.chunks[c.entity_path].append(c)
        self.timelines = {t for cs in self.chunks.values() for c in cs for t in c.timeline_names}

    def rows(self, entity: str, component: str, *, static: bool = False) -> list[tuple]:
        """[(sim_time s, step, value list)] of every row that has `component`."""
        out = []
        for c in self.chunks.get(entity, []):
            if c.is_static != static:
                continue
            rb = c.to_record_batch()
            if component not in rb.schema.names:
                continue
            vals = rb.column(component).to_pylist()
            if static:
                out += [(None, None, v) for v in vals if v is not None]
                continue
            t = rb.column("sim_time").cast(pa.int64()).to_numpy() * 1e-9
            step = (rb.column("step").to_pylist() if "step" in rb.schema.names
                    else [None] * len(vals))
            out += [(ti, si, v) for ti, si, v in zip(t, step, vals) if v is not None]
        return sorted(out, key=lambda r: r[0] if r[0] is not None else -1.0)

    def scalars(self, entity: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rows = self.rows(entity, "Scalars:scalars")
        t = np.array([r[0] for r in rows])
        step = np.array([r[1] for r in rows])
        v = np.array([r[2][0] for r in rows])
        return t, step, v

    def texts(self, entity: str, component: str) -> list[str]:
        return [r[2][0] for r in self.rows(entity, component)] + \
               [r[2][0] for r in self.rows(entity, component, static=True)]

    def series(self, entity: str, timeline: str) -> tuple[np.ndarray, np.ndarray]:
        """(time s, value) of a scalar series on a duration timeline, sorted by time."""
        out = []
        for c in self.chunks.get(entity, []):
            rb = c.to_record_batch()
            if c.is_static or "Scalars:scalars" not in rb.schema.names:
                continue
            t = rb.column(timeline).cast(pa.int64()).to_numpy() * 1e-9
            out += [(ti, v[0]) for ti, v in zip(t, rb.column("Scalars:scalars").to_pylist())
                    if v is not None]
        out.sort()
        return np.array([o[0] for o in out]), np.array([o[1] for o in out])

    def static_values(self, entity: str, component: str) -> list:
        """The values of a static component (the last row logged)."""
        rows = self.rows(entity, component, static=True)
        return rows[-1][2] if rows else []


def rerun_cli() -> str | None:
    """The `rerun` command beside this Python, else on PATH, else None."""
    import shutil
    import sys

    beside = Path(sys.executable).parent / "rerun"
    return str(beside) if beside.exists() else shutil.which("rerun")


# Written once the recorder starts (walls, probes, blueprints: about 35 kB); frames beyond it
# come only from the step loop, where an interrupt ends the run with a partial result.
STEP_LOOP_BYTES = 100_000


def wait_for_step_loop(out: Path, proc, seconds: float = 180) -> None:
    """Until `orepass run` into `out` is inside its step loop: its recording.rrd.partial holds
    frames. The file alone is not enough: on a loaded machine the recorder and the fill take
    seconds after creating it, and an interrupt there ends the run with no result at all."""
    import time

    partial = out / "recording.rrd.partial"
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and proc.poll() is None:
        if partial.exists() and partial.stat().st_size > STEP_LOOP_BYTES:
            return
        time.sleep(0.1)


def assert_interrupted_output_sound(out: Path) -> None:
    """What an interrupted `orepass run` leaves: no temporary file, a non-empty recording that
    `rerun rrd verify` accepts (where the rerun command is installed)."""
    import subprocess

    assert not list(out.glob("*.tmp"))
    rrd = out / "recording.rrd"
    assert rrd.stat().st_size > 0
    if rerun_cli():
        check = subprocess.run([rerun_cli(), "rrd", "verify", str(rrd)], capture_output=True,
                               text=True, timeout=60)
        assert check.returncode == 0, check.stdout + check.stderr
