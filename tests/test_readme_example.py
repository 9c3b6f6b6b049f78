"""The README's closed-loop script runs as written and the robot shifts its weight."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _script() -> str:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) == 1, "the README has one Python example"
    return blocks[0]


@pytest.mark.slow
def test_readme_script_runs_as_written(tmp_path):
    script = tmp_path / "example.py"
    script.write_text(_script())
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    line = next(l for l in proc.stdout.splitlines() if l.startswith("CoM [m]:"))
    com = np.array([float(v) for v in line.split("[", 2)[2].strip(" ]").split()])
    # By t = 2.5 s the CoM is shifting toward the right foot (y < 0), upright height.
    assert com[1] < -0.02 and 0.8 < com[2] < 0.9
