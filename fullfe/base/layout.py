"""The output folder's layout, defined once: where the main job and every command that reads
its results put and find each thing under ``out``.

    out/fe/<profile>/             the FE's run of one profile (fullfe.runs.run)
    out/fe/summary.csv            the sweep's summary
    out/rom/rom.npz               the reduced model (rom.reduction.io)
    out/rom/<part>/               its training's and checks' runs: greedy, calibration, cv,
                                  validation, and its predictions of the Table-4 profiles
    out/report/                   the report, its claims and its figures (analysis)

Plain paths only (no NumPy, no JAX): a query's own process reads it.
"""

from __future__ import annotations

from pathlib import Path

FE = "fe"
ROM = "rom"
REPORT = "report"
ROM_FILE = "rom.npz"


def fe_folder(out: str | Path) -> Path:
    """``out/fe``: every FE run of the main job."""
    return Path(out) / FE


def profile_folder(out: str | Path, name: str) -> Path:
    """``out/fe/<name>``: the FE run of one profile."""
    return fe_folder(out) / name


def rom_folder(out: str | Path, part: str | None = None) -> Path:
    """``out/rom``, or its ``part`` (``greedy``, ``calibration``, ``cv``, ``validation``, a
    profile's prediction)."""
    base = Path(out) / ROM
    return base / part if part else base


def rom_file(out: str | Path) -> Path:
    """``out/rom/rom.npz``: the reduced model of the main job."""
    return rom_folder(out) / ROM_FILE


def report_folder(out: str | Path) -> Path:
    """``out/report``: the report."""
    return Path(out) / REPORT
