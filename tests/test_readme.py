"""The README's Python examples run as a newcomer would copy them: each code block as a script
of its own (so ``if __name__ == "__main__":`` holds, as Dask's local workers need)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_the_readme_has_python_examples():
    assert len(BLOCKS) >= 2


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_python_block_runs_as_copied(tmp_path, index):
    if "distributed" in BLOCKS[index]:
        pytest.importorskip("distributed")
    script = tmp_path / f"readme_block_{index}.py"
    script.write_text(BLOCKS[index])
    res = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert res.returncode == 0, res.stderr[-3000:]
