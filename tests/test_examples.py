"""The worked example runs start to end and its plan passes the verifier."""

import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).parents[1] / "examples"


def test_walkthrough_plans_verifies_and_draws(tmp_path):
    result = subprocess.run([sys.executable, str(EXAMPLES / "walkthrough.py"), str(tmp_path)],
                            capture_output=True, text=True, timeout=600, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    lines = result.stdout.splitlines()
    assert any(line.startswith("4. the schedule MR starts from") for line in lines)
    assert any(line.startswith("6. PASS") for line in lines), result.stdout
    assert (tmp_path / "walkthrough_gait.png").stat().st_size > 1000
