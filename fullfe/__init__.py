"""pennate.fullfe: the full-fidelity finite element model of a pennate muscle-tendon complex.

Importing this package is cheap: JAX is imported only by the modules that compute (so that
``pennate --help`` answers at once). It arranges two JAX settings for when JAX loads:

- double precision (``JAX_ENABLE_X64``): with a bulk modulus of 1e5 N/cm^2 and stresses of
  order 1 N/cm^2, single precision cannot resolve the dilatation;
- ``EQX_ON_ERROR=nan`` (unless set, and only if equinox is not yet imported): equinox's
  runtime checks inside diffrax otherwise embed a host callback whose identity changes with
  every process, so that the persistent compilation cache never hits for the reduced model.
  Our solvers report failures through their results (``converged`` flags, diffrax
  ``RESULTS``), not through those checks.

The model document is ``fullfe/MODEL.md``.
"""

import importlib
import os
import sys
from importlib.metadata import PackageNotFoundError, version

if "equinox" not in sys.modules:
    os.environ.setdefault("EQX_ON_ERROR", "nan")
if "jax" in sys.modules:  # imported before us: switch it now
    sys.modules["jax"].config.update("jax_enable_x64", True)
else:  # read by JAX when it is first imported
    os.environ["JAX_ENABLE_X64"] = "1"

try:
    __version__ = version("pennate")  # the one place: pyproject.toml
except PackageNotFoundError:  # a source tree that is not installed
    __version__ = "0+unknown"


def enable_compilation_cache(path: str | None = None) -> str | None:
    """Keep JAX's compiled kernels on disk so that a new process does not compile again.

    The folder is ``path``, else ``$PENNATE_JAX_CACHE``, else ``~/.cache/pennate/jax``;
    ``PENNATE_JAX_CACHE=off`` disables it. It holds code that this process will run, so it is
    used only when it is private to this user (:func:`fullfe.private.private_folder`: made
    with mode 0700, owner and mode checked, no symlink); otherwise a warning says why and
    nothing is cached. Returns the folder used (or None).
    """
    path = path or os.environ.get("PENNATE_JAX_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache", "pennate", "jax")
    if path == "off":
        return None
    import logging

    from .private import UnsafeFolder, private_folder

    try:
        private_folder(path)
    except (UnsafeFolder, OSError) as err:
        logging.getLogger(__name__).warning(f"warning: no compilation cache: {err}")
        return None
    import jax

    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


_LAZY = {"NewtonOptions": ".newton", "Problem": ".problem", "Support": ".problem",
         "Traction": ".problem", "QuasiStatic": ".quasistatic", "Solution": ".quasistatic",
         "StepFailure": ".quasistatic", "solve_quasistatic": ".quasistatic",
         "History": ".history"}


def __getattr__(name: str):
    """The engine's names, imported on first use (PEP 562)."""
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module 'fullfe' has no attribute {name!r}")


__all__ = ["History", "NewtonOptions", "Problem", "QuasiStatic", "Solution", "StepFailure",
           "Support", "Traction", "__version__", "enable_compilation_cache",
           "solve_quasistatic"]
