"""The README and the package documents stay true: their Python examples run as written (the
reduced-model ones on the end-to-end run's output folder, a small model trained in the suite),
every ``pennate`` command they show is one the command line accepts, every file they name
exists, and the README is short, for users, and names no folder of the machine it was
measured on."""

import re
import shlex
from pathlib import Path

import pytest

from analysis.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = [README, ROOT / "analysis" / "USAGE.md", ROOT / "analysis" / "FINDINGS.md",
        ROOT / "rom" / "ROM.md", ROOT / "fullfe" / "ENGINE.md", ROOT / "fullfe" / "MODEL.md"]
BLOCKS = [(doc, code) for doc in DOCS
          for code in re.findall(r"```python\n(.*?)```", doc.read_text(), flags=re.S)]
MACHINE = re.compile(r"(?<![\w.~])(/(work|tmp|home|root|mnt|scratch|Users)/|~/)")
"""A path of a machine: an absolute folder of a home or scratch disk, or a home folder."""


def test_docs_have_examples():
    assert len(BLOCKS) >= 5
    assert any(doc == README for doc, _ in BLOCKS)


@pytest.mark.parametrize("doc,code", BLOCKS,
                         ids=[f"{d.stem}{i}" for i, (d, _) in enumerate(BLOCKS)])
def test_doc_example_runs(doc, code, tmp_path, monkeypatch, request):
    if 'load_rom("out")' in code:  # the output folder: the suite's own small one
        out, _ = request.getfixturevalue("e2e")
        (tmp_path / "out").symlink_to(out, target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(doc), "exec"), {})


def test_the_readme_is_short_and_its_first_screen_gets_a_user_going():
    lines = README.read_text().splitlines()
    assert len(lines) <= 300, len(lines)
    first = "\n".join(lines[:45])
    assert "pennate reproduce --out out" in first and "pytest -q" in first
    assert "```python" in first and "load_rom" in first
    assert re.search(r"about \*\*\d+(\.\d+)? minutes\*\*", first)  # the main job's time
    assert "out/report/index.html" in first  # where the results land
    assert "{{" not in README.read_text()  # no placeholder left


@pytest.mark.parametrize("doc", [README], ids=["README"])
def test_no_machine_paths_and_every_named_file_exists(doc):
    text = doc.read_text()
    assert not MACHINE.search(text), MACHINE.search(text)
    named = set(re.findall(r"\]\(([^)#:]+)\)", text))  # relative links
    named |= {m for m in re.findall(r"`([\w./-]+\.(?:py|md|toml))`", text) if "/" in m}
    missing = [p for p in sorted(named) if not (doc.parent / p).exists()]
    assert not missing, missing


def _commands(text: str) -> list[str]:
    """The ``pennate ...`` command lines of ``text``: in code blocks, and inline in
    backticks (a table cell may join two with ``·``)."""
    found = []
    for block in re.findall(r"```(?:bash|sh)?\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            for part in line.split("&&"):
                part = part.split("#")[0].strip()
                if part.startswith("pennate "):
                    found.append(part)
    found += [c for c in re.findall(r"`(pennate [^`]+)`", text)]
    return found


def test_every_command_in_the_readme_is_one_the_command_line_accepts():
    commands = _commands(README.read_text())
    assert len(commands) >= 10
    parser = build_parser()
    for cmd in commands:
        argv = shlex.split(cmd)[1:]
        try:
            args = parser.parse_args(argv)
        except SystemExit as e:  # argparse's exit on an unknown command or option
            pytest.fail(f"the README's `{cmd}` is refused by the command line ({e})")
        assert args.command is not None, cmd


def test_the_check_of_commands_catches_a_wrong_one():
    """The negative control: a command that does not exist, or an option it lacks."""
    parser = build_parser()
    for bad in ("pennate reproduse --out out", "pennate query --colour red"):
        with pytest.raises(SystemExit):
            parser.parse_args(shlex.split(bad)[1:])
    assert _commands("`pennate fe --out x` and\n```bash\npennate report --out x  # c\n```") \
        == ["pennate report --out x", "pennate fe --out x"]
    assert MACHINE.search("measured in /work/rn3 here") and not MACHINE.search("out/rom/x")


def test_ci_runs_the_readmes_test_command_and_lets_nothing_skip_quietly():
    """`.ci/run` runs what the README says (`ruff check .`, `pytest -q`), sets `CI=true` so
    that a missing browser, Dash or Dask fails instead of skipping, and shows a failed
    browser install instead of hiding it."""
    ci = (ROOT / ".ci" / "run").read_text()
    readme = README.read_text()
    assert "export CI=true" in ci and "set -euo pipefail" in ci
    assert "ruff check ." in ci and ci.rstrip().endswith("python -m pytest -q")
    assert "ruff check . && pytest -q" in readme
    assert 'echo "$log"' in ci and ">/dev/null 2>&1 ||" not in ci
