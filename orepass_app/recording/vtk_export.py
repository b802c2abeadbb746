"""A run as a ParaView time series: VTU frames (meshio) indexed by PVD collections.

DEM users post-process particles in ParaView, as LIGGGHTS, Yade and MercuryDPM users do from
their VTK dumps. Per recorded frame (the scenario's recording.fps, the Rerun recording's
cadence) the folder gets:

- particles_NNNNNN.vtu: one vertex per grain centre (z = 0, metres), with point data
  `id`, `radius` (m; for an angular grain its circumradius), `velocity` (m/s, 3 components
  for ParaView's Glyph filter), `angular_velocity` (rad/s), `angle` (rad) and `band`
  (0 / 1: the colour bands of the fill, -1 before the trim);
- grains_NNNNNN.vtu (angular grains only): each grain's outline as a polygon cell, cell data
  `id` and `band`;
- contacts_NNNNNN.vtu (when the scenario records contacts): one line per contact from the
  grain's centre to the other grain's centre (or to the wall contact point), cell data
  `force` (N, the contact impulse of the last step over dt) and `wall` (1 for a wall);
- particles.pvd, grains.pvd, contacts.pvd: the collections ParaView opens as time series,
  `timestep` = simulated time since the fill began (s);
- frames.csv: per frame its number, sim_time_s, flow_time_s (since the gate opened; empty
  before) and the grains in the pass.

The folder is written as DIR.partial and renamed to DIR when the run ends whole; an
interrupted run leaves DIR.partial with its frames and collections so far.
"""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..engine.observers import DischargeCounter, Frame, ProbeSampler
from ..engine.world import World
from .run_recording import placed_outlines

SERIES = ("particles", "grains", "contacts")


def _meshio():
    try:
        import meshio
    except ImportError:
        from ..errors import InputError

        raise InputError("", "--vtk", "VTK output needs meshio: pip install "
                                      "'orepass[vtk]'") from None
    return meshio


class VtkRecorder:
    """The run loop's Recorder protocol (engine/simulation.py), writing VTU frames."""

    def __init__(self, folder: str | Path, *, fps: float = 30.0, contacts: bool = True):
        self.meshio = _meshio()
        self.folder = Path(folder)
        self.partial = self.folder.with_name(self.folder.name + ".partial")
        self.period_s = 1.0 / fps
        self.contacts = contacts
        self.frames: dict[str, list[tuple[float, str]]] = {s: [] for s in SERIES}
        self.index: list[dict] = []
        if self.partial.exists():
            shutil.rmtree(self.partial)
        self.partial.mkdir(parents=True)

    def start(self, world: World, probes: ProbeSampler, discharge: DischargeCounter) -> None:
        self.world = world
        shapes = world.shapes
        self._outlines = (list(shapes.outline) if shapes is not None and len(world.radius)
                          else None)

    def release(self, fr: Frame, n_particles: int) -> None:
        pass

    def settle_point(self, t: float, ratio: float, ke: float) -> None:
        pass

    def frame(self, fr: Frame, colour_band: np.ndarray | None) -> None:
        st, w = fr.state, self.world
        k = len(self.frames["particles"])
        band = (colour_band[st.pid].astype(np.int32) if colour_band is not None
                else np.full(len(st.pid), -1, np.int32))
        self.index.append(dict(frame=k, sim_time_s=fr.t, flow_time_s=fr.t_flow,
                               particles=len(st.pid)))
        pts = _xyz(st.pos)
        angle = st.angle if st.angle is not None else np.zeros(len(st.pid))
        self._write("particles", k, fr.t, self.meshio.Mesh(
            pts, [("vertex", np.arange(len(pts))[:, None])],
            point_data=dict(id=st.pid.astype(np.int32), radius=w.radius[st.pid],
                            velocity=_xyz(st.vel), angular_velocity=st.angvel, angle=angle,
                            band=band)))
        if self._outlines is not None:
            self._write("grains", k, fr.t, self._grains(st, angle, band))
        if self.contacts:
            self._write("contacts", k, fr.t, self._contacts(fr))

    def _grains(self, st, angle, band):
        """Outline polygons, one cell block per vertex count (VTK polygons vary; meshio's
        blocks do not)."""
        sizes = np.array([len(self._outlines[i]) for i in st.pid], dtype=np.int64)
        points, blocks, ids, bands = [], [], [], []
        start = 0
        for n in np.unique(sizes):
            j = np.flatnonzero(sizes == n)
            body = np.stack([self._outlines[i] for i in st.pid[j]])
            points.append(placed_outlines(body, st.pos[j], angle[j]).reshape(-1, 2))
            blocks.append(("polygon", start + np.arange(len(j) * n).reshape(len(j), n)))
            ids.append(st.pid[j].astype(np.int32))
            bands.append(band[j])
            start += len(j) * n
        pts = _xyz(np.concatenate(points)) if points else np.zeros((0, 3))
        return self.meshio.Mesh(pts, blocks, cell_data=dict(id=ids, band=bands))

    def _contacts(self, fr: Frame):
        st, c, w = fr.state, fr.contacts, self.world
        row = np.full(len(w.radius), -1, dtype=np.int64)
        row[st.pid] = np.arange(len(st.pid))
        ia = row[c.a]
        wall = c.b < 0
        ib = np.where(wall, -1, row[np.where(wall, 0, c.b)])
        ok = (ia >= 0) & (wall | (ib >= 0))
        a_pos = st.pos[ia[ok]]
        b_pos = np.where(wall[ok][:, None], c.point[ok], st.pos[np.maximum(ib[ok], 0)])
        pts = _xyz(np.concatenate([a_pos, b_pos])) if ok.any() else np.zeros((0, 3))
        m = int(ok.sum())
        lines = np.column_stack([np.arange(m), np.arange(m, 2 * m)])
        return self.meshio.Mesh(pts, [("line", lines)],
                                cell_data=dict(force=[c.force(w.dt)[ok]],
                                               wall=[wall[ok].astype(np.int32)]))

    def _write(self, series: str, k: int, t: float, mesh) -> None:
        name = f"{series}_{k:06d}.vtu"
        mesh.write(self.partial / name, binary=True, compression="zlib")
        self.frames[series].append((t, name))

    def finish(self, result, probes: ProbeSampler, discharge: DischargeCounter) -> None:
        pass

    def close(self, complete: bool) -> Path:
        """Write the collections; rename DIR.partial to DIR when `complete` (the old DIR
        goes). Returns the folder that holds the frames."""
        from ..tables import table_bytes

        for series, frames in self.frames.items():
            if frames:
                write_pvd(self.partial / f"{series}.pvd", frames)
        (self.partial / "frames.csv").write_bytes(table_bytes(self.index, "csv"))
        if not complete:
            return self.partial
        if self.folder.exists():
            shutil.rmtree(self.folder)
        self.partial.rename(self.folder)
        return self.folder


def write_pvd(path: Path, frames: list[tuple[float, str]]) -> None:
    """A ParaView collection: each (time s, file) as a DataSet of the series."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    coll = ET.SubElement(root, "Collection")
    for t, name in frames:
        ET.SubElement(coll, "DataSet", timestep=repr(float(t)), group="", part="0", file=name)
    ET.ElementTree(root).write(path, xml_declaration=True, encoding="utf-8")


def read_pvd(path: Path) -> list[tuple[float, Path]]:
    """(time s, frame path) of a collection, in order (tests and scripts)."""
    root = ET.parse(path).getroot()
    return [(float(d.get("timestep")), path.parent / d.get("file"))
            for d in root.iter("DataSet")]


def _xyz(xy: np.ndarray) -> np.ndarray:
    return np.column_stack([xy, np.zeros(len(xy))]) if len(xy) else np.zeros((0, 3))


class TeeRecorder:
    """Several recorders on one run, at the first one's cadence."""

    def __init__(self, *recorders):
        self.recorders = recorders
        self.period_s = recorders[0].period_s

    def __getattr__(self, name: str):
        calls = [getattr(r, name) for r in self.recorders]

        def every(*args, **kwargs):
            for call in calls:
                call(*args, **kwargs)
        return every
