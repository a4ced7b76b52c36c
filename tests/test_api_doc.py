"""Every Python block of docs/api.md runs as written (in a fresh namespace, in a scratch folder)."""

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"
BLOCKS = re.findall(r"^```python\n(.*?)^```$", DOC.read_text(), flags=re.S | re.M)


def test_the_page_has_its_examples():
    assert len(BLOCKS) >= 6


@pytest.mark.parametrize("code", BLOCKS, ids=[f"block{i}" for i in range(len(BLOCKS))])
def test_the_example_runs(code, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # the examples save models in the working folder
    exec(compile(code, f"{DOC.name} example", "exec"), {"__name__": "__doc_example__"})
    assert capsys.readouterr().out  # every example shows its result
