"""The reduced model's programs exported once (``jax.export``) and kept in the compilation
cache folder, so that a new process (a CLI query, ``pennate infer``) skips tracing them: the
solve, and the force inference's Jacobian for a given number of activation coefficients.

Tracing the jitted solve takes about 9 s on this machine, the inference's Jacobian about 12 s
per basis size, and XLA's persistent cache skips neither; the exported StableHLO is read back
in milliseconds, and its compilation is then a hit of the persistent cache. An artifact lives
in ``<JAX cache>/exports/`` (our own cache, never a file the user hands us), under a key of
everything it depends on: the reduced operator's arrays, the time grid, the Newton control,
the source of ``fullfe`` and ``rom``, the JAX version and backend, the program's name and its
argument shapes. The folder is used only when it is private to the user
(:mod:`fullfe.base.private`), and a failure to write an artifact never fails the call.
Without a compilation cache (``PENNATE_JAX_CACHE=off``) nothing is kept.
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


def _exported(model, name: str, make, shapes):
    """The call of the program ``make()`` (a jitted function of arguments of ``shapes``,
    :class:`jax.ShapeDtypeStruct`) exported under ``name``, made and stored on first use;
    ``None`` when there is no private compilation cache folder."""
    from jax import export

    folder = _folder()
    if folder is None:
        return None
    try:
        private_folder(folder)  # its programs run here: only from a folder of our own
    except (UnsafeFolder, OSError) as err:
        log.warning(f"warning: the exported {name} is not cached: {err}")
        return None
    sig = hashlib.sha256(repr([(name, s.shape, str(s.dtype)) for s in shapes]).encode())
    path = folder / f"{export_key(model)}-{sig.hexdigest()[:12]}.jaxexport"
    if path.is_file():
        try:
            return export.deserialize(bytearray(path.read_bytes())).call
        except Exception:  # a stale or damaged artifact of our own cache: make it again
            path.unlink(missing_ok=True)
    exp = export.export(make())(*shapes)
    try:
        with atomic_path(path) as tmp:
            Path(tmp).write_bytes(exp.serialize())
    except OSError as err:  # a full disk, a read-only cache: the answer all the same
        log.warning(f"warning: the exported {name} could not be cached: {err}")
    return exp.call


def _shape(x) -> jax.ShapeDtypeStruct:
    x = jnp.asarray(x)
    return jax.ShapeDtypeStruct(x.shape, x.dtype)


def exported_solve(model):
    """A function ``activation (nt,) -> outputs`` (as :func:`rom.reduced.dynamics.solve_history`)
    from the exported artifact (:func:`_exported`), or ``None``."""
    times = jnp.asarray(model.times)

    def make():
        from rom.reduced.dynamics import solve_history  # diffrax: only to make the artifact

        return jax.jit(lambda a: solve_history(model.op, times, a, model.control))

    return _exported(model, "solve", make, (_shape(times),))


def exported_jacobian(model, B, theta, Q, W, N):
    """A function ``(B, theta, Q, W, N) -> J`` (as
    :func:`rom.reduced.differentiable.series_jacobian` of this model's operator and grid) for
    arguments shaped as these, from the exported artifact (:func:`_exported`), or ``None``."""
    times = jnp.asarray(model.times)

    def make():
        from rom.reduced.differentiable import series_jacobian

        return jax.jit(lambda *x: series_jacobian(model.op, times, *x))

    return _exported(model, "series_jacobian", make,
                     tuple(_shape(x) for x in (B, theta, Q, W, N)))
