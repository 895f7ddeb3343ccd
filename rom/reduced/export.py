"""The reduced model's solve exported once (``jax.export``) and kept in the compilation cache
folder, so that a new process (a CLI query) skips tracing it.

Tracing the jitted solve takes about 9 s on this machine and XLA's persistent cache does not
skip it; the exported StableHLO is read back in milliseconds, and its compilation is then a
hit of the persistent cache. The artifact lives in ``<JAX cache>/exports/`` (our own cache,
never a file the user hands us), under a key of everything it depends on: the reduced
operator's arrays, the time grid, the Newton control, the source of ``fullfe`` and ``rom``,
the JAX version and backend. The folder is used only when it is private to the user
(:mod:`fullfe.base.private`), and a failure to write the artifact never fails the solve. Without
a compilation cache (``PENNATE_JAX_CACHE=off``) nothing is kept.
"""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from fullfe.base.io import atomic_path
from fullfe.base.private import UnsafeFolder, private_folder

log = logging.getLogger(__name__)


def _source_hash() -> str:
    import fullfe
    import rom

    h = hashlib.sha256()
    for pkg in (fullfe, rom):
        root = Path(pkg.__file__).parent
        for f in sorted(root.rglob("*.py")):
            h.update(f.read_bytes())
    return h.hexdigest()


def export_key(model) -> str:
    """A key of everything the exported solve depends on."""
    h = hashlib.sha256()
    for leaf in jax.tree.leaves(model.op):
        h.update(np.asarray(leaf).tobytes())
    h.update(np.asarray(model.times).tobytes())
    h.update(repr(tuple(model.control)).encode())
    h.update(jax.__version__.encode())
    h.update(jax.default_backend().encode())  # a program lowered for one backend only
    h.update(_source_hash().encode())
    return h.hexdigest()[:24]


def _folder() -> Path | None:
    cache = jax.config.jax_compilation_cache_dir
    return None if not cache else Path(cache) / "exports"


def exported_solve(model):
    """A function ``activation (nt,) -> outputs`` (as :func:`rom.reduced.dynamics.solve_history`)
    from the exported artifact, made and stored on first use; ``None`` when there is no
    compilation cache folder."""
    from jax import export

    folder = _folder()
    if folder is None:
        return None
    try:
        private_folder(folder)  # its programs run here: only from a folder of our own
    except (UnsafeFolder, OSError) as err:
        log.warning(f"warning: the exported solve is not cached: {err}")
        return None
    path = folder / f"{export_key(model)}.jaxexport"
    if path.is_file():
        try:
            exp = export.deserialize(bytearray(path.read_bytes()))
        except Exception:  # a stale or damaged artifact of our own cache: make it again
            path.unlink(missing_ok=True)
            return exported_solve(model)
    else:
        from rom.reduced.dynamics import solve_history  # diffrax: only to make the artifact

        times = jnp.asarray(model.times)
        fn = jax.jit(lambda a: solve_history(model.op, times, a, model.control))
        exp = export.export(fn)(jax.ShapeDtypeStruct(times.shape, times.dtype))
        try:
            with atomic_path(path) as tmp:
                Path(tmp).write_bytes(exp.serialize())
        except OSError as err:  # a full disk, a read-only cache: the answer all the same
            log.warning(f"warning: the exported solve could not be cached: {err}")
    return exp.call
