"""The README's commands and example must keep working."""

import re
from pathlib import Path

import pytest

README = (Path(__file__).parent.parent / "README.md").read_text()


def test_readme_has_one_setup_main_job_and_test_command():
    assert len(re.findall(r"## Install\n\n.*?```bash\n(.*?)```", README, re.S)) == 1
    assert "python -m pytest tests" in README
    assert "python -m rl_zoo3.train --algo dfp --env MountainCar-v0" in README


def run_example(section: str) -> dict:
    code = re.search(rf"## {section}\n\n.*?```python\n(.*?)```", README, re.S).group(1)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    return namespace


@pytest.mark.slow
def test_quick_start_example_runs():
    assert run_example("Quick start")["future"].shape == (2, 2, 6, 2)


@pytest.mark.slow
def test_ensemble_example_runs():
    assert run_example("Ensemble-DFP")["members"].shape == (1, 5, 2, 6, 1)


@pytest.mark.slow
def test_environments_example_runs():
    assert run_example("Environments")["model"].num_timesteps == 1_000
