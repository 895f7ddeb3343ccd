"""Saving and loading a reduced model keeps its basis and weights and checks the model."""

import re

import numpy as np
import pytest

from fullfe.base.config import load_config
from fullfe.muscle.model import build_model
from rom.reduction.io import load_reductor, read_meta, save_reductor
from rom.reduction.reductor import GalerkinReductor


def test_round_trip_keeps_basis_weights_and_meta(coarse_cfg, tmp_path):
    fom = build_model(coarse_cfg)
    n_free = int((~fom.problem.constrained()).sum())
    basis = np.random.default_rng(0).standard_normal((n_free, 4))
    weights = np.zeros((fom.mesh.t.shape[1], 4))
    weights[[1, 5], [0, 3]] = [0.5, 2.0]
    path = save_reductor(tmp_path / "rom.npz", GalerkinReductor(fom, basis, weights),
                         train=["L_A0.1"])
    back = load_reductor(path, fom)
    np.testing.assert_array_equal(back.basis, basis)
    np.testing.assert_array_equal(back.weights, weights)
    meta = read_meta(path)
    assert meta["train"] == ["L_A0.1"] and meta["n_points"] == 2
    assert meta["config_hash"] == fom.hash


def test_loading_for_another_configuration_is_refused(coarse_cfg, tmp_path):
    fom = build_model(coarse_cfg)
    n_free = int((~fom.problem.constrained()).sum())
    path = save_reductor(tmp_path / "rom.npz", GalerkinReductor(fom, np.eye(n_free)[:, :3]))
    other = build_model(load_config(mesh=coarse_cfg["mesh"], time=coarse_cfg["time"],
                                    fibre={"sigma_max": 25.0}))
    with pytest.raises(ValueError, match="retrain"):
        load_reductor(path, other)
    with pytest.raises(ValueError, match="does not exist"):
        load_reductor(tmp_path / "missing.npz", fom)


def test_snapshots_load_back_from_a_full_model_run(coarse_cfg, tmp_path):
    from fullfe.muscle.profiles import get_profile
    from fullfe.runs.run import run_profile
    from rom.reduction.snapshots import fe_snapshots, load_snapshots

    fom = build_model(coarse_cfg)
    run_profile(fom, get_profile("NL5_A0.5"), out=tmp_path)
    disk = load_snapshots(tmp_path / "fe" / "NL5_A0.5")
    mem = fe_snapshots(fom, "NL5_A0.5")
    assert disk.name == "NL5_A0.5"
    np.testing.assert_allclose(disk.u, mem.u, rtol=0, atol=1e-10)  # two FE runs: Newton tol
    np.testing.assert_allclose(disk.history.force, mem.history.force, rtol=1e-8)
    for key in ("D_p", "A_e1", "E_gmax"):
        np.testing.assert_allclose(disk.history[key], mem.history[key], rtol=1e-8, atol=1e-12)
    with pytest.raises(ValueError, match="snapshots.npz"):
        load_snapshots(tmp_path)


def test_corrupt_or_truncated_file_is_a_clear_error(coarse_cfg, tmp_path):
    fom = build_model(coarse_cfg)
    basis = np.eye(int((~fom.problem.constrained()).sum()))[:, :3]
    path = save_reductor(tmp_path / "rom.npz", GalerkinReductor(fom, basis), modes=3)
    assert read_meta(path)["packages"]["jax"]
    data = path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    (tmp_path / "junk.npz").write_bytes(b"not a zip file at all")
    for bad in ("cut.npz", "junk.npz"):
        with pytest.raises(ValueError, match="corrupt or truncated"):
            load_reductor(tmp_path / bad, fom)


def _rewrite(path, out, **changes):
    """A copy of the model file ``path`` at ``out`` with some arrays or meta changed and its
    recorded hash left as it was (what an edit or a transplant leaves)."""
    import json

    with np.load(path, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    meta = json.loads(str(arrays.pop("meta")))
    meta.update(changes.pop("meta", {}))
    arrays.update(changes)
    np.savez(out, meta=json.dumps(meta), **arrays)
    return out


def _error_model_arrays(n_features=10, n=6, groups=3):
    rng = np.random.default_rng(3)
    X = rng.random((n, n_features))
    return {"cal_X": X, "cal_Y": rng.random((n, groups)), "cal_coef": rng.random((2, groups, 4)),
            "cal_delta": np.ones((2, groups))}


def test_a_changed_model_file_is_refused_and_an_unhashed_one_loses_its_error_model(
        coarse_cfg, tmp_path):
    """The content hash: an edited error model (the arrays that make answers 'trusted') or
    basis is refused; a file without a hash (an older version's) loads without its error
    model. Arrays of the wrong shape or not finite are refused, each with a clear error."""
    fom = build_model(coarse_cfg)
    n_free = int((~fom.problem.constrained()).sum())
    red = GalerkinReductor(fom, np.eye(n_free)[:, :3])
    path = save_reductor(tmp_path / "rom.npz", red)
    assert read_meta(path)["content_sha256"]
    assert load_reductor(path, fom).error_model is None  # none was saved
    with np.load(path) as f:
        basis = f["basis"]
    edited = _rewrite(path, tmp_path / "edited.npz", **_error_model_arrays())
    moved = _rewrite(path, tmp_path / "moved.npz", basis=basis * 1.0001)
    claimed = _rewrite(path, tmp_path / "claimed.npz", meta={"n_modes": 7})
    for bad in (edited, moved, claimed):
        with pytest.raises(ValueError, match="does not match its recorded hash"):
            load_reductor(bad, fom)
    blank = _rewrite(edited, tmp_path / "blank.npz", meta={"content_sha256": None})
    with pytest.raises(ValueError, match="does not match its recorded hash"):
        load_reductor(blank, fom)
    import json

    with np.load(edited, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    meta = json.loads(str(arrays.pop("meta")))
    meta.pop("content_sha256")
    np.savez(tmp_path / "older.npz", meta=json.dumps(meta), **arrays)
    older = load_reductor(tmp_path / "older.npz", fom)  # an older version's file: it loads,
    assert older.error_model is None  # but the error model it claims is not used


def _saved(cfg, tmp_path):
    """``(model, metadata, arrays)`` of a small model file saved in ``tmp_path``."""
    import json

    fom = build_model(cfg)
    n_free = int((~fom.problem.constrained()).sum())
    path = save_reductor(tmp_path / "rom.npz", GalerkinReductor(fom, np.eye(n_free)[:, :3]))
    with np.load(path, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    return fom, json.loads(str(arrays.pop("meta"))), arrays


@pytest.mark.parametrize(("name", "value", "match"), [
    ("basis", "nan", "'basis' is not all finite"),
    ("basis", "short", r"'basis' has shape \(\d+, 3\), expected"),
    ("weights", "wide", r"'weights' has shape \(\d+, 5\), expected"),
])
def test_bad_arrays_are_refused(coarse_cfg, tmp_path, name, value, match):
    import json

    from rom.reduction.io import content_hash

    fom, meta, arrays = _saved(coarse_cfg, tmp_path)
    a = arrays[name].copy()
    arrays[name] = {"nan": np.where(a == a.max(), np.nan, a), "short": a[:-2],
                    "wide": np.concatenate([a, a[:, :1]], axis=1)}[value]
    meta["content_sha256"] = content_hash(meta, arrays)  # consistent, yet wrong
    np.savez(tmp_path / "bad.npz", meta=json.dumps(meta), **arrays)
    with pytest.raises(ValueError, match=match):
        load_reductor(tmp_path / "bad.npz", fom)


@pytest.mark.parametrize(("kind", "match"), [
    ("pickle", "holds pickled Python objects, which pennate never loads"),
    ("object array", "holds pickled Python objects, which pennate never loads"),
    ("wrong format", r"is not a pennate-rom/\d+ file \(format 'someone-else/1'\)"),
])
def test_a_bad_model_file_is_a_clear_error_with_exit_status_2(coarse_cfg, tmp_path, capsys, kind,
                                                               match):
    """`pennate query` on a pickled, object-array or foreign model file: nothing unpickled,
    a message that names the file and what is wrong, status 2, nothing written."""
    import json
    import pickle

    from analysis.cli import main

    _, meta, arrays = _saved(coarse_cfg, tmp_path)
    bad = tmp_path / "bad.npz"
    if kind == "pickle":
        bad.write_bytes(pickle.dumps({"meta": meta, **arrays}))
    elif kind == "object array":
        np.savez(bad, meta=json.dumps(meta), **{**arrays, "basis": np.array([{}, None])})
    else:
        np.savez(bad, meta=json.dumps({**meta, "format": "someone-else/1"}), **arrays)
    out = tmp_path / "q"
    status = main(["query", "--local", "--profile", "L_A0.1", "--rom", str(bad), "--out",
                   str(out), "--no-fallback"])
    err = capsys.readouterr().err
    assert status == 2 and str(bad) in err
    assert re.search(match, err), err
    assert not out.exists()
