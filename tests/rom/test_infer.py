"""Force inference (`pennate infer`): bad data, the implicit derivative of the reduced solve
against finite differences, recovery of a held-out FE force from its strains, the band's
coverage in a noisy ensemble, the command and its files."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from fullfe.base.layout import rom_file as rom_path
from fullfe.muscle.history import History
from rom.inference.measurements import MIN_SAMPLES, Measurements, parse_noise, sigmas
from rom.reduced.newton import NewtonControl
from rom.reduction.io import load_reductor
from tests.helpers import TRAINED_CALIBRATION

HELD_OUT = "NL5_A0.7"  # not a training profile of the `trained` model
STRAINS = tuple(f"{r}_{q}" for r in "ABCDE" for q in ("e1", "e3", "gmax", "evol"))
assert HELD_OUT in TRAINED_CALIBRATION


def _write(path, header, rows):
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows([header, *rows])
    return path


@pytest.mark.parametrize(("header", "rows", "message"), [
    (["t", "D_e1", "X_p"], [[0.1 * i, 0.0, 0.0] for i in range(6)], "unknown column"),
    (["t", "force"], [[0.1 * i, 0.0] for i in range(6)], "what is inferred"),
    (["t", "D_e1"], [[0.1 * i, 0.0 if i != 3 else "nan"] for i in range(6)],
     "column 'D_e1' has a missing or non-finite value at row 4"),
    (["t", "D_e1"], [[0.3 * i, 0.0] for i in range(6)],
     r"t = 1.2 s lies outside the model.s \[0, 1\] s"),
    (["t", "D_e1"], [[0.1 * i, 0.0] for i in range(MIN_SAMPLES - 1)], "at least 5"),
    (["t", "D_e1"], [[0.1, 0.0], [0.0, 0.0]] + [[0.1 * i, 0] for i in range(2, 6)],
     "increase strictly"),
    (["D_e1"], [[0.0] for _ in range(6)], "no column 't'"),
])
def test_bad_data_gets_a_clear_error(tmp_path, header, rows, message):
    path = _write(tmp_path / "data.csv", header, rows)
    with pytest.raises(ValueError, match=message):
        Measurements.from_csv(path, duration=1.0)


def test_noise_spec_is_checked():
    assert parse_noise(None) is None and parse_noise("auto") is None
    noise = parse_noise("strain=0.002,p=0.1,D_e1=0.003")
    assert np.allclose(sigmas(("D_e1", "E_e1", "A_p"), noise), [0.003, 0.002, 0.1])
    for bad, msg in (("strain", "KIND=SD"), ("force=1", "KIND=SD"), ("p=-1", "> 0"),
                     ("p=x", "not a number")):
        with pytest.raises(ValueError, match=msg):
            parse_noise(bad)
    with pytest.raises(ValueError, match="no noise level for column 'A_p'"):
        sigmas(("A_p",), {"strain": 0.01})


def _model(trained, xtol=None):
    fom, out = trained
    red = load_reductor(rom_path(out), fom)
    return red.reduce(control=NewtonControl(xtol=xtol)) if xtol else red.reduce()


def _truth(trained, name=HELD_OUT) -> History:
    return History.from_csv(trained[1] / "fe" / name / "timeseries.csv")


def test_the_implicit_derivative_matches_finite_differences(trained):
    """The Jacobian through the reduced solve (forward mode, implicit at each converged
    Newton step) against central differences of the robust solve, converged tightly (at the
    default 1e-8 the solve's tolerance shows in the pressure's differences: 2e-3)."""
    from rom.inference.force import ForceInference

    inf = ForceInference(_model(trained, xtol=1e-12))
    theta = np.linspace(0.1, 0.6, inf.B.shape[1])
    cols = ("D_e1", "A_p", "E_gmax")
    J = inf.jacobian(theta, cols)  # (nt, 1 + c, k)
    eps = 1e-4
    for j in (1, 4, 8):
        up, dn = theta.copy(), theta.copy()
        up[j] += eps
        dn[j] -= eps
        hu, hd = inf.solve(up).history, inf.solve(dn).history
        for i, c in enumerate(("force", *cols)):
            fd = (hu[c] - hd[c]) / (2 * eps)
            assert np.max(np.abs(J[:, i, j] - fd)) <= 1e-4 * np.max(np.abs(fd)) + 1e-10, (c, j)


def test_the_finer_bases_jacobian_from_the_missing_directions_is_its_own(trained):
    """The basis error's Jacobian in the finer activation basis, built from the coarse one
    and the directions it lacks (``fine_jacobian``), against that basis's Jacobian taken
    directly (every fine coefficient differentiated). Six coefficients: on this grid of 11
    instants the finer basis (nine) then has directions the coarse one lacks (with the
    default twelve the grid resolves neither basis fully, and the finer adds none)."""
    from rom.inference.force import ForceInference, InferSettings

    inf = ForceInference(_model(trained), InferSettings(coefficients=6))
    theta = np.linspace(0.1, 0.6, inf.B.shape[1])
    cols = ("D_e1", "A_p")
    _, Bf = inf.fine_basis
    J = inf.jacobian(theta, cols)
    # along the coarse basis's own activations (two passes of four, the second padded): J
    np.testing.assert_allclose(inf.along(theta, inf.B, cols), J, rtol=0,
                               atol=1e-9 * np.max(np.abs(J)))
    direct = inf.along(theta, Bf, cols)  # each fine coefficient's activation differentiated
    built = inf.fine_jacobian(theta, cols)
    assert np.linalg.matrix_rank(Bf) > np.linalg.matrix_rank(inf.B)  # directions to add
    assert built.shape == direct.shape == (inf.model.times.size, 3, Bf.shape[1])
    np.testing.assert_allclose(built, direct, rtol=0, atol=1e-9 * np.max(np.abs(direct)))


def test_a_new_process_reads_the_exported_jacobian_instead_of_tracing_it(trained,
                                                                         monkeypatch):
    """The inference's programs are exported to the compilation cache folder
    (rom/reduced/export.py; tracing the Jacobian took 12-16 s per basis size on the default
    model) and read back by a later inference without tracing, with the same values. (That
    they are the implicit derivative: the finite-difference test above, which runs them.)"""
    import jax
    from jax import export

    from rom.inference.force import ForceInference
    from rom.reduced.export import export_key

    model = _model(trained)
    inf = ForceInference(model)
    theta = np.linspace(0.1, 0.6, inf.B.shape[1])
    J = inf.jacobian(theta, ("D_e1",))
    folder = Path(jax.config.jax_compilation_cache_dir) / "exports"
    made = sorted(folder.glob(f"{export_key(model)}-*.jaxexport"))
    assert len(made) >= 2  # the solve and this basis's Jacobian
    monkeypatch.setattr(export, "export", lambda *a, **k: pytest.fail("traced again"))
    again = ForceInference(_model(trained))  # as a new process: a new model object
    assert np.array_equal(again.jacobian(theta, ("D_e1",)), J)
    assert sorted(folder.glob(f"{export_key(model)}-*.jaxexport")) == made


def test_noise_free_fe_strains_recover_the_held_out_force(trained):
    from rom.inference.force import ForceInference

    truth = _truth(trained)
    res = ForceInference(_model(trained)).fit(Measurements.from_history(truth, STRAINS))
    assert res.solution.all_converged and res.sigma_source == "estimated"
    assert np.max(np.abs(res.force - truth.force)) <= 0.02 * np.max(truth.force)
    # the data fixes the history: the noise's part of the band (the coefficients' standard
    # deviations) is small; the whole band, with the model's and the basis's, covers the FE
    assert np.max(res.band_parts["noise"]) <= 0.02 * np.max(truth.force)
    assert np.all((truth.force >= res.force_lo) & (truth.force <= res.force_hi))


def test_the_band_covers_the_truth_at_about_its_rate(trained):
    """Twelve noise draws on the FE's strain at two RoIs: the 95 % band covers the FE's force
    at about that rate, and its width matches the spread of the estimates."""
    from rom.inference.force import ForceInference

    truth = _truth(trained)
    inf = ForceInference(_model(trained))
    noise = {"strain": 0.002}
    rng = np.random.default_rng(7)
    est, half, noise_half, cover = [], [], [], []
    for _ in range(12):
        res = inf.fit(Measurements.from_history(truth, ("D_e1", "E_e1"), noise=noise, rng=rng),
                      noise)
        assert res.consistent, res.chi2_per_dof  # the residuals are the noise's
        est.append(res.force)
        half.append((res.force_hi - res.force_lo) / 2)
        noise_half.append(res.band_parts["noise"])
        cover.append((truth.force >= res.force_lo) & (truth.force <= res.force_hi))
    est, half, noise_half = np.array(est), np.array(half), np.array(noise_half)
    coverage = float(np.mean(np.array(cover)[:, 1:]))  # t = 0: the rest state, band 0
    assert 0.8 <= coverage <= 1.0
    spread = np.std(est[:, 1:], axis=0, ddof=1)
    predicted = np.mean(noise_half[:, 1:], axis=0) / 1.96  # the noise's part of the band
    ratio = np.median(predicted / spread)
    assert 0.5 <= ratio <= 2.0, ratio
    # a noise level claimed four times below the data's: the misfit is flagged
    data = Measurements.from_history(truth, ("D_e1", "E_e1"), noise=noise, rng=rng)
    res = inf.fit(data, {"strain": 0.0005})
    assert res.consistent is False and res.chi2_per_dof > 4


def test_on_noise_free_held_out_data_the_band_covers_the_fe_force(trained):
    """Noise-free FE strains of the held-out profiles: the band (noise, reduced model and
    activation basis) covers the FE's force at >= 90 % of the instants after the start; the
    noise's part alone, the band before the other two were added, covers far less there
    (the residuals are no noise)."""
    from rom.inference.force import ForceInference

    inf = ForceInference(_model(trained))
    cover, noise_only = [], []
    for name in TRAINED_CALIBRATION:
        truth = _truth(trained, name)
        res = inf.fit(Measurements.from_history(truth, ("D_e1", "E_e1", "A_p")))
        assert res.solution.all_converged
        f = truth.force[1:]
        lo, hi = res.force_lo[1:], res.force_hi[1:]
        cover.append((f >= lo) & (f <= hi))
        n = res.band_parts["noise"][1:]
        noise_only.append(np.abs(f - res.force[1:]) <= n)
        assert set(res.band_parts) == {"noise", "reduced model", "activation basis"}
    coverage, before = float(np.mean(cover)), float(np.mean(noise_only))
    assert coverage >= 0.9, coverage  # measured 1.0
    assert before < 0.9, before  # the noise's band alone: measured 0.67


def test_pennate_infer_writes_the_estimate_and_its_records(trained, tmp_path):
    from analysis.cli import main

    truth = _truth(trained)
    rows = [[t, a, b] for t, a, b in zip(truth.times[::2], truth["D_e1"][::2],
                                         truth["D_p"][::2], strict=True)]
    data = _write(tmp_path / "mri.csv", ["t", "D_e1", "D_p"], rows)
    out = trained[1]
    status = main(["infer", "--data", str(data), "--out", str(out), "--noise",
                   "strain=0.002,p=0.1", "--baseline", "8"])
    folder = out / "infer" / "mri"
    meta = json.loads((folder / "meta.json").read_text())
    assert status == (0 if meta["trusted"] and meta["consistent"] is not False else 1)
    assert meta["consistent"] is not None and meta["chi2_per_dof"] > 0
    assert meta["noise"] == {"source": "given", "sd": {"D_e1": 0.002, "D_p": 0.1}}
    assert meta["estimate"] is not None and "upper" in meta["estimate"]
    with open(folder / "estimate.csv") as f:
        est = list(csv.reader(f))
    assert est[0] == ["t", "activation", "force", "force_lo", "force_hi", "force_baseline"]
    values = np.array(est[1:], dtype=float)
    assert values.shape == (truth.times.size, 6) and np.all(np.isfinite(values))
    assert np.all(values[:, 3] <= values[:, 2]) and np.all(values[:, 2] <= values[:, 4])
    assert np.max(np.abs(values[:, 2] - truth.force)) <= 0.1 * np.max(truth.force)
    with open(folder / "residuals.csv") as f:
        assert next(csv.reader(f))[:4] == ["t", "D_e1_measured", "D_e1_fitted", "D_e1_residual"]
    assert (folder / "fit.png").stat().st_size > 10_000
    # bad input: a clear error, exit status 2, nothing written
    assert main(["infer", "--data", str(data), "--out", str(tmp_path), "--noise", "q=1"]) == 2
    assert not (tmp_path / "infer").exists()


@pytest.mark.slow
def test_the_study_scores_both_methods_and_writes_its_section(trained, tmp_path):
    """`pennate study infer` on one held-out profile of the coarse model: every sensor set and
    noise level scored for both methods, both parts' files, the report's section; a second
    run does no work."""
    from analysis.report.infer import infer_section, read_summary
    from analysis.studies.infer import NOISE_LEVELS, ROI_SETS, SENSOR_SETS, run_infer_study

    out = trained[1]
    folder = run_infer_study(out, rom_path(out), jobs=1, profiles=[HELD_OUT])
    rows = read_summary(folder)
    assert len(rows) == len(SENSOR_SETS) * len(NOISE_LEVELS) * 2
    assert all(0 <= r["median"] <= r["p90"] <= r["worst"] < 1 for r in rows)
    assert all(0 <= r["coverage"] <= 1 for r in rows if r["method"] == "physics")
    strains = next(r for r in rows if (r["sensors"], r["noise"], r["method"]) ==
                   ("strains, all RoIs", "low", "physics"))
    assert strains["worst"] <= 0.05  # the noise-free recovery's 2 %, with noise
    assert len(read_summary(folder, "summary_roi.csv")) == len(ROI_SETS) * 2
    assert (folder / "infer_study.png").stat().st_size > 10_000
    md = "\n".join(infer_section(folder, tmp_path))
    assert "| strains, all RoIs | low |" in md and "estimates the force best" in md
    assert "RoI A" in md and (tmp_path / "infer_study.png").is_file()
    stamp = (folder / "cases" / f"{HELD_OUT}.json").stat().st_mtime_ns
    run_infer_study(out, rom_path(out), jobs=1, profiles=[HELD_OUT])
    assert (folder / "cases" / f"{HELD_OUT}.json").stat().st_mtime_ns == stamp


def test_data_file_names_are_sanitised_and_a_bom_is_dropped(tmp_path):
    """A data file named '...csv' (stem '..') must not name OUT/infer/.. (OUT itself); a
    byte-order mark before the header is not part of the column 't'."""
    rows = [[0.1 * i, 0.01 * i] for i in range(6)]
    dots = _write(tmp_path / "...csv", ["t", "D_e1"], rows)
    assert Measurements.from_csv(dots, duration=1.0).name == "data"
    odd = _write(tmp_path / "mri scan (1).csv", ["t", "D_e1"], rows)
    assert Measurements.from_csv(odd, duration=1.0).name == "mri_scan__1_"
    bom = tmp_path / "bom.csv"
    bom.write_text("\ufefft,D_e1\n" + "\n".join(f"{t},{v}" for t, v in rows) + "\n",
                   encoding="utf-8")
    m = Measurements.from_csv(bom, duration=1.0)
    assert m.columns == ("D_e1",) and np.allclose(m.values[:, 0], [r[1] for r in rows])


def test_too_large_data_gets_an_error_naming_the_limit(tmp_path):
    from fullfe.base.io import MAX_CSV_ROWS

    n = MAX_CSV_ROWS + 1
    path = _write(tmp_path / "big.csv", ["t", "D_e1"], [[i / n, 0.0] for i in range(n)])
    with pytest.raises(ValueError, match=rf"{n} data rows; a CSV input may have at most"):
        Measurements.from_csv(path, duration=1.0)
