"""The README's Python examples run as written (keeps the README true)."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_has_examples():
    assert len(BLOCKS) >= 2


@pytest.mark.parametrize("code", BLOCKS, ids=[f"block{i}" for i in range(len(BLOCKS))])
def test_readme_example_runs(code, tmp_path, monkeypatch):
    if "run_profile(model" in code and "out=" in code:
        pytest.skip("runs a full profile")
    if "out/rom/rom.npz" in code:
        pytest.skip("needs the reduced model of the main job")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(README), "exec"), {})
