"""Save and load a trained reduced model: basis, cubature weights and their provenance.

One ``.npz`` file holds the arrays and a JSON ``meta`` string: the full model's configuration
and its hash (a reduced model is only valid for the configuration it was trained on), the
package versions, and whatever the caller records (training profiles, settings, cubature
residual...). :func:`load_rom` rebuilds the reduced model from the file alone.

Loading checks what the file claims. ``meta["content_sha256"]`` is a SHA-256 of every array
(name, dtype, shape, bytes) and of the rest of the metadata: a file whose content does not
match it (edited, damaged, an error model taken from another file) is refused, and so is one
whose arrays have the wrong shapes or are not finite. A file written before the hash existed
loads without its error model (so no answer from it is trusted: the FE answers), with a
warning. The hash detects change, not forgery: a model file must be trusted like code.
"""

from __future__ import annotations

import hashlib
import json
import logging
import zipfile
from pathlib import Path

import numpy as np

from fullfe import __version__
from fullfe.base.io import atomic_path
from fullfe.base.layout import rom_file
from fullfe.muscle.model import MuscleModel
from rom.reduction.reductor import GalerkinReductor

FORMAT = "pennate-rom/2"  # 2: Gauss-point cubature weights (n_elements, 4)

HASH = "content_sha256"
"""The metadata key of the file's content hash (:func:`content_hash`)."""

log = logging.getLogger(__name__)


def content_hash(meta: dict, arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 of ``arrays`` (by name: dtype, shape, bytes) and of ``meta`` without its own
    hash (canonical JSON)."""
    h = hashlib.sha256()
    rest = {k: v for k, v in meta.items() if k != HASH}
    h.update(json.dumps(rest, sort_keys=True, default=_plain).encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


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
        info["error_model"] = reductor.error_model.names()
    info = json.loads(json.dumps(info, default=_plain))  # as it will be read back
    info[HASH] = content_hash(info, arrays)
    with atomic_path(path) as tmp:
        np.savez(tmp, meta=json.dumps(info), **arrays)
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
    except ValueError as err:
        if "Object arrays" in str(err) or _pickled(path):
            raise ValueError(f"'{path}' holds pickled Python objects, which pennate never "
                             f"loads: a reduced model file holds plain arrays and JSON "
                             f"(`pennate rom train` writes one)") from err
        raise ValueError(f"'{path}' is not a readable reduced model file (corrupt or "
                         f"truncated?): {err}") from err
    except (OSError, KeyError, EOFError, zipfile.BadZipFile) as err:
        raise ValueError(f"'{path}' is not a readable reduced model file (corrupt or "
                         f"truncated?): {err}") from err
    if not isinstance(meta, dict):
        raise ValueError(f"'{path}': its metadata is not a JSON object")
    return meta, data


def _pickled(path: Path) -> bool:
    """Whether the file starts as a pickle does (protocol 2 or later)."""
    with open(path, "rb") as f:
        return f.read(1) == b"\x80"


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
    hashed = _check_content(path, meta, data)
    _check_arrays(path, data, fom)
    indicator = None
    if "indicator_modes" in data:
        indicator = (data["indicator_modes"], data["indicator_weights"])
    from rom.estimate.calibration import ErrorModel

    red = GalerkinReductor(fom, data["basis"], data["weights"], indicator,
                           lifted=bool(meta.get("lifted", False)))
    red.error_model = ErrorModel.from_arrays(data, meta.get("error_model")) if hashed else None
    if hashed and red.error_model is None and "cal_X" in data:
        log.warning(f"warning: '{path}' holds an older kind of error model: no answer from it "
                    f"is trusted; retrain it (pennate rom train)")
    red.envelope = meta.get("envelope", {})
    return red


def _check_content(path: Path, meta: dict, data: dict) -> bool:
    """True when the file's content hash matches; False for a file without one (a warning);
    a clear error when it does not match."""
    if HASH not in meta:
        log.warning(f"warning: '{path}' has no content hash (written by an older version): "
                    f"its error model is not used, so no answer from it is trusted; retrain "
                    f"it (pennate rom train)")
        return False
    if meta[HASH] != content_hash(meta, data):
        raise ValueError(f"'{path}': its content does not match its recorded hash (edited or "
                         f"damaged): retrain it (pennate rom train)")
    return True


def _check_arrays(path: Path, data: dict, fom: MuscleModel) -> None:
    """Shapes against ``fom`` and finiteness of every array, or a clear error."""
    n_free = int((~fom.problem.constrained()).sum())
    n_elem = int(fom.mesh.t.shape[1])
    if "basis" not in data or "weights" not in data:
        raise ValueError(f"'{path}' lacks its basis or its cubature weights")
    r = data["basis"].shape[1] if data["basis"].ndim == 2 else None
    want = {"basis": (n_free, r), "weights": (n_elem, 4),
            "indicator_modes": (n_free, None), "indicator_weights": (n_elem, 4)}
    for name, shape in want.items():
        if name not in data:
            continue
        got = data[name].shape
        if len(got) != 2 or any(w is not None and g != w for g, w in zip(got, shape,
                                                                          strict=True)):
            raise ValueError(f"'{path}': array '{name}' has shape {got}, expected "
                             f"{tuple('any' if w is None else w for w in shape)}")
    for name, a in data.items():
        if not np.issubdtype(a.dtype, np.number) or not np.all(np.isfinite(a)):
            raise ValueError(f"'{path}': array '{name}' is not all finite numbers")


def load_rom(path: str | Path):
    """The reduced model of a ROM file (or of an output folder's ``rom/rom.npz``), on the
    full model of the configuration recorded in it: ``rom = load_rom("out")``."""
    from fullfe.muscle.model import build_model

    path = Path(path)
    if path.is_dir():
        path = rom_file(path)
    if not path.is_file():
        raise ValueError(f"reduced model file '{path}' does not exist: run `pennate rom train` "
                         f"or `pennate reproduce` first")
    cfg = read_meta(path).get("config")
    if not isinstance(cfg, dict):
        raise ValueError(f"'{path}' records no configuration: load it with "
                         f"load_reductor(path, build_model(cfg)) and the configuration it was "
                         f"trained on")
    return load_reductor(path, build_model(cfg)).reduce()
