"""pennate.fullfe: the full-fidelity finite element model of a pennate muscle-tendon complex.

Importing this package switches JAX to double precision: with a bulk modulus of 1e5 N/cm^2
and stresses of order 1 N/cm^2, single precision cannot resolve the dilatation.

It also sets ``EQX_ON_ERROR=nan`` (unless already set, and only if equinox is not yet
imported): equinox's runtime checks inside diffrax otherwise embed a host callback whose
identity changes with every process, so that the persistent compilation cache never hits for
the reduced model (measured: a repeated ``pennate query`` compiled for 21 s every time; with
it, the compiled solve loads from the cache in 4 s). Our solvers report failures through
their results (``converged`` flags, diffrax ``RESULTS``), not through those checks.
"""

import os
import sys

if "equinox" not in sys.modules:
    os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)


def enable_compilation_cache(path: str | None = None) -> str | None:
    """Keep JAX's compiled kernels on disk so that a new process does not compile again.

    The folder is ``path``, else ``$PENNATE_JAX_CACHE``, else ``~/.cache/pennate/jax``;
    ``PENNATE_JAX_CACHE=off`` disables it. Returns the folder used (or None).
    """
    path = path or os.environ.get("PENNATE_JAX_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache", "pennate", "jax")
    if path == "off":
        return None
    os.makedirs(path, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


__version__ = "0.1.0"

from .newton import NewtonOptions  # noqa: E402
from .problem import Problem, Support, Traction  # noqa: E402
from .quasistatic import QuasiStatic, Solution, StepFailure, solve_quasistatic  # noqa: E402

__all__ = ["NewtonOptions", "Problem", "QuasiStatic", "Solution", "StepFailure", "Support",
           "Traction", "solve_quasistatic", "__version__"]
