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

import os
import sys

if "equinox" not in sys.modules:
    os.environ.setdefault("EQX_ON_ERROR", "nan")
if "jax" in sys.modules:  # imported before us: switch it now
    sys.modules["jax"].config.update("jax_enable_x64", True)
else:  # read by JAX when it is first imported
    os.environ["JAX_ENABLE_X64"] = "1"

from fullfe.base.lazy import lazy_exports  # noqa: E402  (after the JAX settings)


def enable_compilation_cache(path: str | None = None) -> str | None:
    """Keep JAX's compiled kernels on disk so that a new process does not compile again.

    The folder is ``path``, else ``$PENNATE_JAX_CACHE``, else ``~/.cache/pennate/jax``;
    ``PENNATE_JAX_CACHE=off`` disables it. It holds code that this process will run, so it is
    used only when it is private to this user (:func:`fullfe.base.private.private_folder`: made
    with mode 0700, owner and mode checked, no symlink); otherwise a warning says why and
    nothing is cached. Returns the folder used (or None).
    """
    path = path or os.environ.get("PENNATE_JAX_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache", "pennate", "jax")
    if path == "off":
        return None
    import logging

    from fullfe.base.private import UnsafeFolder, private_folder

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


__getattr__, __dir__ = lazy_exports(globals(), {
    "NewtonOptions": "fullfe.fem.newton", "Problem": "fullfe.fem.problem",
    "Support": "fullfe.fem.problem", "Traction": "fullfe.fem.problem",
    "QuasiStatic": "fullfe.fem.quasistatic", "Solution": "fullfe.fem.quasistatic",
    "StepFailure": "fullfe.fem.quasistatic", "solve_quasistatic": "fullfe.fem.quasistatic",
    "History": "fullfe.muscle.history", "__version__": "fullfe.base.version"})
"""The engine's names, imported on first use."""

__all__ = ["History", "NewtonOptions", "Problem", "QuasiStatic", "Solution", "StepFailure",
           "Support", "Traction", "__version__", "enable_compilation_cache",
           "solve_quasistatic"]
