"""Output writers: Parquet time series and ParaView (VTK) files.

Both are safe against interruption: every snapshot is written to a
temporary file and renamed into place only when complete, so a run that is
killed (even with SIGKILL) leaves every earlier snapshot readable.

- :class:`ParquetWriter` — one dataset per run (a directory), one file per
  snapshot (``particles/part-000042.parquet``), each with ``time_s`` and
  ``step`` columns; read the whole series with ``pyarrow.dataset`` or
  :func:`read_series`.
- :class:`VTKWriter` — particles as VTK unstructured grids of vertices
  (``.vtu``, shown with ParaView's *Point Gaussian* representation), fields
  as hexahedral unstructured grids, plus ``.pvd`` collections that ParaView
  opens as a time series. Files are written by ``meshio``; the ``.pvd``
  collection is built with ``xml.etree``. :func:`read_vtu` reads them back (a
  snapshot without particles too, which ``meshio.read`` cannot).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any, Optional, Union

import numpy as np
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from .errors import OutputError

PathLike = Union[str, Path]


def _tmp_of(path: Path) -> Path:
    return path.with_name("." + path.name + ".tmp")


def _write_tmp(path: Path, write) -> None:
    """Calls ``write(tmp)`` (``tmp`` = :func:`_tmp_of` of ``path``) and syncs it; on any
    failure or interrupt (a full disk, Ctrl-C) the temporary is deleted before the
    exception goes on."""
    tmp = _tmp_of(path)
    try:
        write(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
    except BaseException as e:
        tmp.unlink(missing_ok=True)
        if isinstance(e, OSError) and not isinstance(e, OutputError):
            raise OutputError(f"cannot write {path}: {e}") from e
        raise


def _atomic_write(path: Path, write) -> None:
    """Calls ``write(tmp_path)`` then renames into place (a crash leaves no partial file,
    an interrupt or a full disk no temporary). The temporary's name is known before any
    of it is written, so an interrupt that lands anywhere, also between the write and the
    rename, removes it."""
    tmp = _tmp_of(path)
    try:
        _write_tmp(path, write)
        os.replace(tmp, path)
    except BaseException as e:
        tmp.unlink(missing_ok=True)
        if isinstance(e, OSError) and not isinstance(e, OutputError):
            raise OutputError(f"cannot write {path}: {e}") from e
        raise


def _atomic_write_all(items: list[tuple[Path, Any]]) -> None:
    """Writes every ``(path, write)`` to its temporary first, then renames them all in the
    given order: one snapshot's files appear together or not at all (except a kill between
    two renames, which the writers repair on their next start)."""
    # the temporaries' names are known before any is written: an interrupt or a failure
    # anywhere (while writing, between the writes and the renames, between two renames)
    # removes those not yet renamed (a renamed one no longer exists under its name)
    tmps = [_tmp_of(path) for path, _ in items]
    try:
        for path, write in items:
            _write_tmp(path, write)
        for (path, _), tmp in zip(items, tmps):
            os.replace(tmp, path)
    except BaseException as e:
        for t in tmps:
            t.unlink(missing_ok=True)
        if isinstance(e, OSError) and not isinstance(e, OutputError):
            raise OutputError(f"cannot write {path}: {e}") from e
        raise


def _remove_temporaries(directory: Path) -> None:
    """Deletes the temporaries a killed run left (``.<name>.tmp``)."""
    if directory.is_dir():
        for t in directory.rglob(".*.tmp"):
            t.unlink(missing_ok=True)


def _with_time(table: pa.Table, time_s: float, step: int) -> pa.Table:
    n = table.num_rows
    table = table.append_column(pa.field("time_s", pa.float64(), metadata={"unit": "s"}), pa.array(np.full(n, time_s)))
    return table.append_column("step", pa.array(np.full(n, step, dtype=np.int64)))


MODES = ("new", "overwrite", "append")


def _check_mode(mode: str) -> str:
    if mode not in MODES:
        raise OutputError(f"mode = {mode!r}: allowed: 'new' (refuse a directory that holds snapshots), 'overwrite' (delete them first), 'append' (continue their series)")
    return mode


def _earlier_run(directory: Path, files: list[Path], mode: str, writer: str) -> None:
    """Refuses (mode 'new') or deletes (mode 'overwrite') the snapshot files of an earlier run."""
    if not files:
        return
    if mode == "new":
        raise OutputError(
            f"{writer}({str(directory)!r}): the directory holds {len(files)} snapshot files of an earlier run "
            f"(e.g. {files[0].name}); writing into it would mix two runs. Choose another directory, or pass "
            "mode='overwrite' to delete them first (ifprs run --overwrite), or mode='append' to continue "
            "that run's series (a run restored from its checkpoint)"
        )
    if mode == "overwrite":
        for f in files:
            f.unlink(missing_ok=True)


class ParquetWriter:
    """Appends particle (and optionally field) snapshots to a Parquet dataset in ``directory``.

    ``mode``: ``"new"`` (default) refuses a directory that already holds snapshots (two runs
    in one dataset read back as one series, e.g. 27 rows per step from runs of 20 and 7
    rocks); ``"overwrite"`` deletes them first; ``"append"`` continues their numbering (a
    run restored from a checkpoint of the run that wrote them)."""

    def __init__(
        self,
        directory: PathLike,
        *,
        particles: bool = True,
        fields: bool = False,
        forces: bool = False,
        fields_plane: Optional[tuple] = None,
        fields_every: int = 1,
        mode: str = "new",
    ):
        """``fields_plane = ("y", 0.0)`` keeps only the layer of cells nearest to y = 0
        (a mid-plane slice for pictures); ``fields_every = k`` writes fields with every
        k-th snapshot only."""
        _check_mode(mode)
        self.directory = Path(directory)
        if self.directory.exists() and not self.directory.is_dir():
            raise OutputError(f"ParquetWriter({str(directory)!r}): is a file, not a directory")
        _earlier_run(
            self.directory,
            sorted(self.directory.glob("particles/part-*.parquet")) + sorted(self.directory.glob("fields/part-*.parquet")),
            mode,
            "ParquetWriter",
        )
        self.particles = particles
        self.fields = fields
        self.forces = forces
        self.fields_plane = fields_plane
        self.fields_every = max(1, int(fields_every))
        self.count = 0
        for kind, on in (("particles", particles), ("fields", fields)):
            if on:
                try:
                    (self.directory / kind).mkdir(parents=True, exist_ok=True)
                except OSError as e:
                    raise OutputError(f"cannot create {self.directory / kind}: {e}") from e
        _remove_temporaries(self.directory)
        existing = sorted((self.directory / "particles").glob("part-*.parquet")) if particles else []
        self.count = len(existing)
        if particles and fields:
            # a kill between the two renames of a snapshot leaves its field part alone: drop it
            names = {p.name for p in existing}
            for f in (self.directory / "fields").glob("part-*.parquet"):
                if f.name not in names:
                    f.unlink(missing_ok=True)

    def write(self, sim: Any) -> None:
        name = f"part-{self.count:06d}.parquet"
        items = []  # fields first, particles last: a particle part means the snapshot is whole
        if self.fields and self.count % self.fields_every == 0:
            f = sim.fields()
            if self.fields_plane is not None:
                axis, value = self.fields_plane
                c = f.column(axis).to_numpy()
                levels = np.unique(c)
                keep = c == levels[np.argmin(np.abs(levels - value))]
                f = f.filter(pa.array(keep))
            ft = _with_time(f, sim.time, sim.step_count)
            items.append((self.directory / "fields" / name, lambda p: pq.write_table(ft, p)))
        if self.particles:
            t = _with_time(sim.particles(forces=self.forces), sim.time, sim.step_count)
            items.append((self.directory / "particles" / name, lambda p: pq.write_table(t, p)))
        _atomic_write_all(items)
        self.count += 1

    def state(self) -> dict:
        """What :meth:`rewind` needs to bring the directory back to this moment (the
        snapshot count), kept with a run's checkpoint."""
        return {"writer": "parquet", "count": self.count}

    def rewind(self, state: dict) -> None:
        """Deletes the snapshots written after ``state`` (:meth:`state`), e.g. by a run
        that was killed after its last checkpoint, and continues the numbering there."""
        count = int(state["count"])
        for kind in ("particles", "fields"):
            for f in (self.directory / kind).glob("part-*.parquet"):
                if int(f.stem.split("-")[1]) >= count:
                    f.unlink(missing_ok=True)
        self.count = count

    def close(self) -> None:
        pass


def read_series(directory: PathLike, kind: str = "particles") -> pa.Table:
    """Every complete snapshot of a run, as one table sorted by time (partial files are ignored).
    ``directory``: a :class:`ParquetWriter`'s directory, or a run directory that holds one
    as ``parquet/`` (what ``Simulation.run(out=...)``, ``ifprs run`` and ``ifprs sweep`` write)."""
    d = Path(directory) / kind
    if not d.is_dir() and (Path(directory) / "parquet" / kind).is_dir():
        d = Path(directory) / "parquet" / kind
    if not d.is_dir():
        raise OutputError(f"no {kind} dataset in {directory}")
    table = ds.dataset(str(d), format="parquet").to_table()
    return table.sort_by([("step", "ascending")] + ([("id", "ascending")] if "id" in table.column_names else []))


class VTKWriter:
    """Writes ParaView files: ``particles_000042.vtu``, ``fields_000042.vtu`` and ``.pvd`` series."""

    def __init__(self, directory: PathLike, *, particles: bool = True, fields: bool = False, forces: bool = False, mode: str = "new"):
        """``forces``: the particles' fluid-force columns too (``Simulation.particles(forces=True)``).
        ``mode``: ``"new"`` (default) refuses a directory that holds ``.vtu`` / ``.pvd``
        files of an earlier run, ``"overwrite"`` deletes them first, ``"append"`` continues
        the series its ``.pvd`` files list (a run restored from a checkpoint of the run
        that wrote them)."""
        try:
            import meshio  # noqa: F401
        except ImportError as e:  # pragma: no cover
            raise OutputError("VTK output needs the 'meshio' package (pip install meshio)") from e
        _check_mode(mode)
        self.directory = Path(directory)
        if self.directory.exists() and not self.directory.is_dir():
            raise OutputError(f"VTKWriter({str(directory)!r}): is a file, not a directory")
        _remove_temporaries(self.directory)
        _earlier_run(self.directory, sorted(self.directory.glob("*.vtu")) + sorted(self.directory.glob("*.pvd")), mode, "VTKWriter")
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise OutputError(f"cannot create {self.directory}: {e}") from e
        self.particles = particles
        self.fields = fields
        self.forces = forces
        self.count = 0
        self._series: dict[str, list[tuple[float, str]]] = {"particles": [], "fields": []}
        if mode == "append":
            for kind in self._series:
                self._series[kind] = self._read_pvd(kind)
            self.count = max((int(name.rsplit("_", 1)[1].split(".")[0]) + 1 for entries in self._series.values() for _, name in entries), default=0)

    def _read_pvd(self, kind: str) -> list[tuple[float, str]]:
        path = self.directory / f"{kind}.pvd"
        if not path.exists():
            return []
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError as e:
            raise OutputError(f"VTKWriter: cannot continue the series of {path}: {e}") from e
        return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]

    def state(self) -> dict:
        """What :meth:`rewind` needs to bring the directory back to this moment (the
        snapshot count and the series), kept with a run's checkpoint."""
        return {"writer": "vtk", "count": self.count, "series": {k: [list(e) for e in v] for k, v in self._series.items()}}

    def rewind(self, state: dict) -> None:
        """Deletes the snapshots written after ``state`` (:meth:`state`) and puts the
        ``.pvd`` series back as they were then."""
        count = int(state["count"])
        for kind in ("particles", "fields"):
            for f in self.directory.glob(f"{kind}_*.vtu"):
                if int(f.stem.rsplit("_", 1)[1]) >= count:
                    f.unlink(missing_ok=True)
        self._series = {k: [(float(t), str(n)) for t, n in state["series"].get(k, [])] for k in ("particles", "fields")}
        self.count = count
        self._write_pvd()

    def write(self, sim: Any) -> None:
        import meshio

        if self.particles:
            t = sim.particles(forces=self.forces)
            pts = np.column_stack([t.column(c).to_numpy() for c in ("x", "y", "z")]) if t.num_rows else np.zeros((0, 3))
            data = {c: t.column(c).to_numpy() for c in t.column_names if c not in ("x", "y", "z")}
            for base in ("u", "omega_"):
                keys = ("u", "v", "w") if base == "u" else ("omega_x", "omega_y", "omega_z")
                if all(k in data for k in keys):
                    data["velocity" if base == "u" else "angular_velocity"] = np.column_stack([data[k] for k in keys])
            data["radius"] = 0.5 * data["diameter"]
            data = {k: np.asarray(v, dtype=np.float64 if v.dtype.kind == "f" else np.int64) for k, v in data.items()}
            cells = [("vertex", np.arange(len(pts)).reshape(-1, 1))]
            pmesh = meshio.Mesh(pts, cells, point_data=data)
        items, names = [], []
        if self.fields:
            fmesh = fields_mesh(sim.fields(), sim)
            names.append(("fields", f"fields_{self.count:06d}.vtu"))
            items.append((self.directory / names[-1][1], lambda p: meshio.write(p, fmesh, file_format="vtu")))
        if self.particles:
            names.append(("particles", f"particles_{self.count:06d}.vtu"))
            items.append((self.directory / names[-1][1], lambda p: meshio.write(p, pmesh, file_format="vtu")))
        # both files of the snapshot, then the series that lists them (an interrupt before the
        # series leaves it listing the snapshots before: never a file it lacks)
        _atomic_write_all(items)
        for kind, name in names:
            self._series[kind].append((sim.time, name))
        self._write_pvd()
        self.count += 1

    def _write_pvd(self) -> None:
        for kind, entries in self._series.items():
            if not entries:  # nothing written yet (or rewound to before the first snapshot)
                (self.directory / f"{kind}.pvd").unlink(missing_ok=True)
                continue
            root = ET.Element("VTKFile", type="Collection", version="0.1")
            coll = ET.SubElement(root, "Collection")
            for t, name in entries:
                ET.SubElement(coll, "DataSet", timestep=repr(float(t)), group="", part="0", file=name)
            tree = ET.ElementTree(root)
            _atomic_write(self.directory / f"{kind}.pvd", lambda p: tree.write(p, xml_declaration=True, encoding="utf-8"))

    def close(self) -> None:
        self._write_pvd()


_VTK_DTYPES = {"Float32": np.float32, "Float64": np.float64, "Int8": np.int8, "Int16": np.int16, "Int32": np.int32, "Int64": np.int64, "UInt8": np.uint8, "UInt16": np.uint16, "UInt32": np.uint32, "UInt64": np.uint64}


def read_vtu(path: PathLike):
    """Reads a ``.vtu`` file that :class:`VTKWriter` wrote, as a ``meshio.Mesh``; a
    snapshot without particles too.

    A snapshot with no particles is written as VTK writes an empty mesh itself
    (``NumberOfPoints="0"``, every point-data array present and empty; ParaView opens
    it and shows nothing), but ``meshio.read`` (5.3) cannot read any file with no cells
    (meshio issue #1412: its cell reader indexes the first cell type). Such a file is
    read here into a mesh of zero points, no cell blocks, and the file's point-data
    arrays (empty, with their types and components); any other file goes to
    ``meshio.read``."""
    import meshio

    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise OutputError(f"cannot read {path}: {e}") from e
    pieces = root.findall("./UnstructuredGrid/Piece")
    if not pieces or any(int(p.get("NumberOfPoints", "-1")) != 0 or int(p.get("NumberOfCells", "-1")) != 0 for p in pieces):
        return meshio.read(path)
    point_data = {}
    for da in pieces[0].findall("./PointData/DataArray"):
        n = int(da.get("NumberOfComponents", "1"))
        dtype = _VTK_DTYPES.get(da.get("type", "Float64"), np.float64)
        point_data[da.get("Name")] = np.zeros((0, n) if n > 1 else (0,), dtype=dtype)
    return meshio.Mesh(np.zeros((0, 3)), [], point_data=point_data)


def fields_mesh(table: pa.Table, sim: Any):
    """Fluid cells as a hexahedral meshio mesh with cell data (solid cells omitted)."""
    import meshio

    faces = sim._engine.grid_faces()
    xf, yf, zf = (np.asarray(f, dtype=np.float64) for f in faces)
    nx, ny, nz = len(xf) - 1, len(yf) - 1, len(zf) - 1
    X, Y, Z = np.meshgrid(xf, yf, zf, indexing="ij")
    pts = np.column_stack([X.ravel(order="F"), Y.ravel(order="F"), Z.ravel(order="F")])

    def pid(i, j, k):
        return i + (nx + 1) * (j + (ny + 1) * k)

    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    i, j, k = (a.ravel(order="F") for a in (i, j, k))
    hexes = np.column_stack(
        [pid(i, j, k), pid(i + 1, j, k), pid(i + 1, j + 1, k), pid(i, j + 1, k), pid(i, j, k + 1), pid(i + 1, j, k + 1), pid(i + 1, j + 1, k + 1), pid(i, j + 1, k + 1)]
    )
    solid = table.column("solid").to_numpy().astype(bool)
    keep = ~solid
    data = {c: [table.column(c).to_numpy()[keep]] for c in table.column_names if c not in ("x", "y", "z")}
    if all(c in data for c in ("u", "v", "w")):
        data["velocity"] = [np.column_stack([data[c][0] for c in ("u", "v", "w")])]
    return meshio.Mesh(pts, [("hexahedron", hexes[keep])], cell_data=data)



def scene_writers(scene: Any, directory: PathLike, mode: str = "new") -> list:
    """The writers a scene's ``[output]`` table asks for, under the run directory
    ``directory``: Parquet snapshots in ``directory/parquet``, ParaView files in
    ``directory/vtk`` (``output.formats``), with the particles, fields (of a scene with a
    fluid; ``output.fields_slice``) and force columns ``[output]`` selects. ``mode`` as for
    :class:`ParquetWriter`. The one place that reads ``[output]``: ``Simulation.run(out=...)``
    uses it, and so do ``ifprs run`` and ``ifprs sweep`` through it."""
    o = scene["output"]
    fields = bool(o["fields"]) and scene["fluid"] is not None
    out = Path(directory)
    writers: list = []
    if "parquet" in o["formats"]:
        plane = None if o["fields_slice"] == "all" else (o["fields_slice"][0], 0.0)
        writers.append(ParquetWriter(out / "parquet", particles=o["particles"], fields=fields, forces=o["forces"], fields_plane=plane, mode=mode))
    if "vtk" in o["formats"]:
        writers.append(VTKWriter(out / "vtk", particles=o["particles"], fields=fields, forces=o["forces"], mode=mode))
    return writers

__all__ = ["ParquetWriter", "VTKWriter", "read_series", "read_vtu", "fields_mesh", "scene_writers"]
