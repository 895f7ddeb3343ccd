"""The README's Python examples run as written (keeps the README true). The reduced-model
example runs on the end-to-end run's output folder (a small model trained in the suite)."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_has_examples():
    assert len(BLOCKS) >= 3


@pytest.mark.parametrize("code", BLOCKS, ids=[f"block{i}" for i in range(len(BLOCKS))])
def test_readme_example_runs(code, tmp_path, monkeypatch, request):
    if 'load_rom("out")' in code:  # the README's output folder: the suite's own small one
        out, _ = request.getfixturevalue("e2e")
        (tmp_path / "out").symlink_to(out, target_is_directory=True)
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(README), "exec"), {})
