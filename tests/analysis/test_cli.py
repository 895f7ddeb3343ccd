import subprocess
import sys

from fullfe import __version__

HELP_IMPORTS = """
import contextlib, io, sys
from analysis.cli import build_parser
parser = build_parser()
cmds = [c for c in parser._subparsers._group_actions[0].choices]
for argv in [["--help"]] + [[c, "--help"] for c in cmds] + [["rom", "train", "--help"]]:
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            parser.parse_args(argv)
        except SystemExit:
            pass
heavy = sorted(m for m in ("jax", "scipy", "skfem", "matplotlib", "sklearn") if m in sys.modules)
print(len(cmds), ",".join(heavy) or "none")
"""


def test_version_and_help():
    out = subprocess.run([sys.executable, "-m", "analysis.cli", "version"], capture_output=True,
                         text=True, check=True).stdout
    assert out.startswith(f"pennate {__version__}")
    out = subprocess.run([sys.executable, "-m", "analysis.cli", "--help"], capture_output=True,
                         text=True, check=True).stdout
    assert "bench" in out and "version" in out


def test_help_imports_nothing_heavy():
    """``--help`` of every command answers without importing JAX, SciPy, scikit-fem,
    matplotlib or scikit-learn (what made it take 6 s; the README gives the measured time)."""
    out = subprocess.run([sys.executable, "-c", HELP_IMPORTS], capture_output=True, text=True,
                         check=True).stdout.split()
    assert int(out[0]) >= 7 and out[1] == "none", out


def test_fe_warns_of_a_history_finer_than_its_grid(tmp_path, monkeypatch, capsys):
    """`pennate fe` names --steps when the time grid does not resolve a history (the FE
    itself is not run here)."""
    import numpy as np

    import fullfe.runs.sweep
    from analysis.cli import main

    t = np.linspace(0.0, 1.0, 2001)
    csv = tmp_path / "osc.csv"
    csv.write_text("t,a\n" + "\n".join(f"{x},{0.5 + 0.4 * np.sin(120 * np.pi * x)}" for x in t))
    ran = []
    monkeypatch.setattr(fullfe.runs.sweep, "run_sweep", lambda profiles, *a, **k: ran.append(
        [p.name for p in profiles]) or [])
    assert main(["fe", "--profiles", f"{csv},L_A0.5", "--out", str(tmp_path / "out"),
                 "--steps", "100"]) == 0
    err = capsys.readouterr().err
    assert ran == [["osc", "L_A0.5"]]
    assert "'osc' has more detail than the 100-step time grid" in err
    assert "--steps 800 resolves it" in err and "'L_A0.5'" not in err
