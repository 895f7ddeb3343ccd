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
