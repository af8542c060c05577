"""The README's commands and examples, and the algorithm pages' examples, must keep working."""

import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).parent.parent
README = (ROOT / "README.md").read_text()


def test_readme_has_one_setup_main_job_and_test_command():
    assert len(re.findall(r"## Install\n\n.*?```bash\n(.*?)```", README, re.S)) == 1
    assert "python -m pytest tests" in README
    assert "python -m rl_zoo3.train --algo dfp --env MountainCar-v0" in README


def run_example(section: str, text: str = README, steps: int | None = None) -> dict:
    """Run the first Python block of ``section``; ``steps`` replaces its training budgets."""
    code = re.search(rf"## {section}\n\n.*?```python\n(.*?)```", text, re.S).group(1)
    if steps is not None:
        code = re.sub(r"\.learn\([\d_]+\)", f".learn({steps})", code)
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


@pytest.mark.slow
def test_dfp_page_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # it saves a model
    namespace = run_example("Example", (ROOT / "docs" / "dfp.md").read_text(), steps=1_000)
    assert namespace["model"].num_timesteps == 1_000
    assert (tmp_path / "dfp_medium.zip").exists()


@pytest.mark.slow
def test_ensemble_dfp_page_example_runs():
    namespace = run_example("Example", (ROOT / "docs" / "ensemble_dfp.md").read_text(), steps=1_000)
    assert namespace["members"].shape == (1, 5, 3, 6, 2)
