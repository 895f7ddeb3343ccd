"""Output files: CSV time series, VTU/PVD fields, NPZ snapshots and JSON sidecars, each
written atomically (to a temporary name in the same folder, then renamed)."""

from __future__ import annotations

import csv
import json
import os
import tempfile
from collections.abc import Iterable, Sequence
from contextlib import contextmanager
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np


@contextmanager
def atomic_path(path: Path):
    """Yield a temporary path next to ``path`` (hidden, same extension, so writers that go by
    the extension still work); rename it onto ``path`` only on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=f"-{path.name}", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; outputs are for people to read
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence]) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for row in rows:
            w.writerow([_fmt(v) for v in row])


def _fmt(v):
    if isinstance(v, float | np.floating):
        return f"{float(v) + 0.0:.10g}"  # + 0.0: no "-0"
    return v


def write_json(path: Path, data: dict) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, sort_keys=True, default=_json_default) + "\n")


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def read_columns(path: Path) -> dict[str, np.ndarray]:
    """A numeric CSV with a header row, as column name -> values (what :func:`write_csv`
    wrote); a clear error for a missing or malformed file."""
    import csv

    try:
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
        data = np.asarray(rows[1:], dtype=float).reshape(len(rows) - 1, len(rows[0]))
    except (OSError, ValueError, IndexError) as err:
        raise ValueError(f"cannot read the numeric CSV '{path}': {err}") from err
    return {c: data[:, i] for i, c in enumerate(rows[0])}


def read_json(path: Path) -> dict | None:
    """The JSON at ``path``, or None if it is missing or unreadable (an interrupted run)."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def write_npz(path: Path, **arrays) -> None:
    """Plain arrays only (``allow_pickle=False`` loads it back)."""
    with atomic_path(path) as tmp:
        np.savez_compressed(tmp, **{k: np.asarray(v) for k, v in arrays.items()})


def write_pvd(path: Path, entries: Sequence[tuple[float, str]]) -> None:
    """A ParaView collection of (time, relative VTU file name)."""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    lines += [f'    <DataSet timestep="{t:.10g}" group="" part="0" file={quoteattr(f)}/>'
              for t, f in entries]
    lines += ["  </Collection>", "</VTKFile>", ""]
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines))


def write_vtu(mesh, path: Path, u: np.ndarray, cell_fields: dict[str, np.ndarray]) -> None:
    """One VTU of the mesh with nodal displacement (as a 3-vector, for ParaView's Warp By
    Vector) and per-element fields."""
    import meshio
    from skfem.io.meshio import to_meshio

    u3 = np.concatenate([u, np.zeros((u.shape[0], 1))], axis=1)
    m = to_meshio(mesh, point_data={"displacement": u3},
                  cell_data={k: [np.asarray(v, dtype=float)] for k, v in cell_fields.items()},
                  encode_cell_data=False)
    m.points = np.concatenate([m.points, np.zeros((m.points.shape[0], 1))], axis=1)
    with atomic_path(path) as tmp:
        meshio.write(str(tmp), m, file_format="vtu")
