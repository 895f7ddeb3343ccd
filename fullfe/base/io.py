"""Output files: CSV time series, VTU/PVD fields, NPZ snapshots and JSON sidecars, each
written atomically (to a temporary name in the same folder, then renamed)."""

from __future__ import annotations

import csv
import functools
import json
import os
import re
import tempfile
from collections.abc import Iterable, Sequence
from contextlib import contextmanager
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np


def umask() -> int:
    """This process's umask (read without changing it where the system says it)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)  # elsewhere: set and restore (not thread-safe, hence last)
    os.umask(mask)
    return mask


def fsync_path(path: Path) -> None:
    """Flush a file's data, or a folder's entries, to the disk."""
    flags = os.O_RDONLY | (os.O_DIRECTORY if os.path.isdir(path) else 0)
    fd = os.open(path, flags)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_tree(folder: Path) -> None:
    """:func:`fsync_path` of every folder under ``folder`` and of ``folder`` (its files are
    flushed as they are written, by :func:`atomic_path`)."""
    for root, _, _ in os.walk(folder, topdown=False):
        fsync_path(Path(root))


@functools.cache
def _renameat2():
    """libc's ``renameat2`` (looked up once: ``find_library`` runs ``ldconfig``), or None."""
    import ctypes
    import ctypes.util

    try:
        return ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True).renameat2
    except (OSError, AttributeError):
        return None


def exchange(a: Path, b: Path) -> None:
    """Swap the folders ``a`` and ``b`` in one step (Linux ``renameat2(RENAME_EXCHANGE)``), so
    that ``b`` is never missing; where the system cannot, ``b`` is moved aside to ``a``'s name
    first (a moment without ``b``, never without a complete copy on the disk)."""
    swap = _renameat2()
    if swap is not None:
        at_fdcwd, rename_exchange = -100, 2
        if swap(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
            return
    aside = Path(f"{a}.aside")
    os.rename(b, aside)
    os.rename(a, b)
    os.rename(aside, a)


@contextmanager
def atomic_path(path: Path):
    """Yield a temporary path next to ``path`` (hidden, same extension, so writers that go by
    the extension still work); on success flush it to the disk, give it the mode the umask
    allows (0666 less the umask, as ``open`` would) and rename it onto ``path``, then flush
    the folder's entry (but in a staging folder, ``.tmp-*``, whose entries are flushed once
    when it is complete: :func:`fsync_tree`): after a crash ``path`` is either the old file or
    the whole new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=f"-{path.name}", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        fsync_path(Path(tmp))
        os.chmod(tmp, 0o666 & ~umask())  # mkstemp makes it private; outputs are for people
        os.replace(tmp, path)
        if not any(part.startswith(".tmp-") for part in path.parent.parts):
            fsync_path(path.parent)  # (a staging folder's entries are flushed when it is done)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence]) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for row in rows:
            w.writerow([_fmt(v) for v in row])


def write_columns(path: Path, header: Sequence[str], columns: Sequence[Sequence]) -> None:
    """The same file as :func:`write_csv` of the rows ``zip(*columns)``, faster for long
    tables: each column is formatted in one pass (a float column as an array, a text column
    as strings that need no CSV quoting)."""
    cells = []
    for col in columns:
        arr = np.asarray(col)
        if arr.dtype.kind == "f":
            cells.append([format(v, ".10g") for v in (arr + 0.0).tolist()])  # + 0.0: no "-0"
        elif all(isinstance(v, str) and not set(v) & set(',"\r\n') for v in col):
            cells.append(list(col))
        else:
            write_csv(path, header, zip(*columns, strict=True))
            return
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        f.write(",".join(header) + "\r\n")  # the csv module's dialect: CRLF
        f.writelines(",".join(row) + "\r\n" for row in zip(*cells, strict=True))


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


MAX_CSV_BYTES = 64 * 2**20
"""The largest CSV input read (bytes): a larger file is refused before it is read."""

MAX_CSV_ROWS = 200_000
"""The most data rows a CSV input may have (a 1-s history sampled at 200 kHz; about 10⁶
samples exhausted the memory of a fit)."""


def check_csv_size(path: Path, rows: int | None = None) -> None:
    """A clear error when the CSV file ``path`` is larger than :data:`MAX_CSV_BYTES`, or has
    more than :data:`MAX_CSV_ROWS` data ``rows`` (when given)."""
    size = Path(path).stat().st_size
    if size > MAX_CSV_BYTES:
        raise ValueError(f"'{path}' is {size / 2**20:.1f} MiB; a CSV input may be at most "
                         f"{MAX_CSV_BYTES // 2**20} MiB")
    if rows is not None and rows > MAX_CSV_ROWS:
        raise ValueError(f"'{path}' has {rows} data rows; a CSV input may have at most "
                         f"{MAX_CSV_ROWS}")


def safe_name(stem: str, default: str) -> str:
    """A file or folder name made of ``stem``: letters, digits, '.', '_' and '-' only, not
    starting with '.' (so never '..' or hidden), ``default`` when nothing is left."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", stem).lstrip(".") or default


def read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    """Header and data rows of a CSV file (a byte-order mark dropped); a clear error naming
    a missing, unreadable, too large or empty file, or the line a parser error is at (the
    one CSV reader of the package)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"missing output file '{path}'")
    check_csv_size(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            rows = []
            for row in reader:
                rows.append(row)
                if len(rows) > MAX_CSV_ROWS + 1:
                    check_csv_size(path, len(rows) - 1)
    except csv.Error as err:
        raise ValueError(f"'{path}', line {reader.line_num}: {err}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"cannot read '{path}': {err}") from None
    if len(rows) < 2:
        raise ValueError(f"'{path}' has no data rows")
    return rows[0], rows[1:]


def numeric_columns(path: Path, header: Sequence[str], rows: Sequence[Sequence[str]],
                    names: Sequence[str]) -> dict[str, np.ndarray]:
    """The columns ``names`` of rows read by :func:`read_csv`, as float arrays."""
    missing = [n for n in names if n not in header]
    if missing:
        raise ValueError(f"'{path}' lacks column(s) {', '.join(missing[:8])}"
                         + (" ..." if len(missing) > 8 else ""))
    idx = [list(header).index(n) for n in names]
    try:
        data = np.array([[float(r[i]) for i in idx] for r in rows], dtype=float)
    except (ValueError, IndexError) as err:
        raise ValueError(f"'{path}' has a malformed row: {err}") from err
    return {n: data[:, j] for j, n in enumerate(names)}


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
