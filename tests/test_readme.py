"""The README's commands and example must keep working."""

import re
from pathlib import Path

import pytest

README = (Path(__file__).parent.parent / "README.md").read_text()


def test_readme_has_one_setup_main_job_and_test_command():
    assert len(re.findall(r"## Install\n\n.*?```bash\n(.*?)```", README, re.S)) == 1
    assert "python -m pytest tests" in README
    assert "python -m sb3_dfp.train --env MountainCar-v0" in README


@pytest.mark.slow
def test_quick_start_example_runs():
    code = re.search(r"## Quick start\n\n```python\n(.*?)```", README, re.S).group(1)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    assert namespace["future"].shape == (2, 2, 6, 2)
