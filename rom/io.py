"""Save and load a trained reduced model: basis, cubature weights and their provenance.

One ``.npz`` file holds the arrays and a JSON ``meta`` string: the full model's configuration
and its hash (a reduced model is only valid for the configuration it was trained on), the
package versions, and whatever the caller records (training profiles, settings, cubature
residual...). :func:`load_rom` rebuilds the reduced model from the file alone.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from fullfe import __version__
from fullfe.io import atomic_path
from fullfe.model import MuscleModel

from .reductor import GalerkinReductor

FORMAT = "pennate-rom/2"  # 2: Gauss-point cubature weights (n_elements, 4)


def package_versions() -> dict[str, str]:
    """Versions of the packages a reduced model's numbers depend on."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("numpy", "scipy", "scikit-fem", "jax", "diffrax", "equinox", "scikit-learn"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "missing"
    return out


def save_reductor(path: str | Path, reductor: GalerkinReductor, **meta) -> Path:
    """Write ``reductor``'s basis and weights with metadata to ``path`` (.npz)."""
    path = Path(path)
    info = {"format": FORMAT, "config_hash": reductor.fom.hash, "config": reductor.fom.cfg,
            "version": __version__,
            "packages": package_versions(),
            "n_modes": int(reductor.basis.shape[1]),
            "n_points": reductor.n_points, **meta}
    arrays = {"basis": reductor.basis, "weights": reductor.weights}
    if reductor.indicator is not None:
        arrays.update(indicator_modes=reductor.indicator[0],
                      indicator_weights=reductor.indicator[1])
    if getattr(reductor, "error_model", None) is not None:
        arrays.update(reductor.error_model.arrays())
    with atomic_path(path) as tmp:
        np.savez(tmp, meta=json.dumps(info, default=_plain), **arrays)
    return path


def _plain(o):
    if isinstance(o, np.generic | np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _read(path: Path, arrays: bool):
    """``(meta, arrays)`` (``None`` unless asked) or a clear error."""
    try:
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(str(f["meta"]))
            data = {k: f[k] for k in f.files if k != "meta"} if arrays else None
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
        raise ValueError(f"'{path}' is not a readable reduced model file (corrupt or "
                         f"truncated?): {err}") from err
    if not isinstance(meta, dict):
        raise ValueError(f"'{path}': its metadata is not a JSON object")
    return meta, data


def read_meta(path: str | Path) -> dict:
    return _read(Path(path), arrays=False)[0]


def load_reductor(path: str | Path, fom: MuscleModel) -> GalerkinReductor:
    """The reductor saved at ``path``, for ``fom``; refuses another model configuration."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"reduced model file '{path}' does not exist")
    meta, data = _read(path, arrays=True)
    if meta.get("format") != FORMAT:
        raise ValueError(f"'{path}' is not a {FORMAT} file (format {meta.get('format')!r})")
    if meta["config_hash"] != fom.hash:
        raise ValueError(f"'{path}' was trained on configuration {meta['config_hash']}, but the "
                         f"model's is {fom.hash}: retrain it (pennate rom train)")
    indicator = None
    if "indicator_modes" in data:
        indicator = (data["indicator_modes"], data["indicator_weights"])
    from .calibration import ErrorModel

    red = GalerkinReductor(fom, data["basis"], data["weights"], indicator)
    red.error_model = ErrorModel.from_arrays(data)
    red.envelope = meta.get("envelope", {})
    return red


def load_rom(path: str | Path):
    """The reduced model of a ROM file (or of an output folder's ``rom/rom.npz``), on the
    full model of the configuration recorded in it: ``rom = load_rom("out")``."""
    from fullfe.model import build_model

    path = Path(path)
    if path.is_dir():
        path = path / "rom" / "rom.npz"
    if not path.is_file():
        raise ValueError(f"reduced model file '{path}' does not exist: run `pennate rom train` "
                         f"or `pennate reproduce` first")
    cfg = read_meta(path).get("config")
    if not isinstance(cfg, dict):
        raise ValueError(f"'{path}' records no configuration: load it with "
                         f"load_reductor(path, build_model(cfg)) and the configuration it was "
                         f"trained on")
    return load_reductor(path, build_model(cfg)).reduce()
