"""
Each extra installed alone, from the wheel, into a fresh virtualenv that sees nothing of this one,
then its commands run from another folder: what a user gets from ``pip install "sb3-dfp[extra]"``.
The venvs are made with uv (seconds, where pip takes a minute an extra); torch is the CPU build
that the README installs first, found where pip finds it (its ``find-links``).
"""

import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from conftest import FAST_ZOO, run

REPOSITORY = Path(__file__).parent.parent
# On one xdist worker: each worker builds its own wheel, and two builds at once share the source
# tree's build/ folder (a wheel without the package came out of that race)
pytestmark = [pytest.mark.integration, pytest.mark.xdist_group("install")]


def torch_requirement() -> str:
    """The running torch, as a local wheel where pip's configuration has one (never a CUDA build from PyPI)."""
    config = subprocess.run([sys.executable, "-m", "pip", "config", "list"], capture_output=True, text=True).stdout
    folders = [Path(folder) for folder in re.findall(r"find-links='([^']+)'", config)]
    version = torch.__version__
    wheels = [wheel for folder in folders for wheel in folder.glob(f"torch-{version}-*.whl")]
    return str(wheels[0]) if wheels else f"torch=={version}"


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("wheels")
    command = [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation", "-w", str(folder)]
    run([*command, str(REPOSITORY)], folder)
    return next(folder.glob("*.whl"))


def fresh_venv(folder: Path, wheel: Path, extra: str) -> str:
    """A new venv (no system site-packages, whatever this interpreter is) with torch then ``wheel[extra]``."""
    venv = folder / "venv"
    run(["uv", "venv", "--quiet", "--python", sys.executable, str(venv)], folder)
    python = str(venv / "bin" / "python")
    requirement = f"{wheel}[{extra}]" if extra else str(wheel)
    run(["uv", "pip", "install", "--quiet", "--python", python, torch_requirement(), requirement], folder)
    return python


def test_the_base_install_trains(tmp_path, wheel):
    python = fresh_venv(tmp_path, wheel, "")
    code = (
        "from sb3_dfp import DFP, MeasurementWrapper; DFP('MlpPolicy', 'MiniGridDFP-Small-v0', learning_starts=50).learn(200)"
    )
    run([python, "-c", code], tmp_path)
    # The venv really is apart from this environment: no zoo in it
    assert subprocess.run([python, "-c", "import rl_zoo3"], capture_output=True).returncode != 0


def test_the_zoo_extra_trains_enjoys_and_optimizes(tmp_path, wheel):
    python = fresh_venv(tmp_path, wheel, "zoo")
    output = run([python, "-m", "rl_zoo3.train", "--algo", "dfp", "--env", "CartPole-v1", "-n", "600", *FAST_ZOO], tmp_path)
    assert f"Loading hyperparameters from: {tmp_path / 'venv'}" in output and "sb3_dfp/hyperparams/dfp.yml" in output
    enjoy = [python, "-m", "rl_zoo3.enjoy", "--algo", "dfp", "--env", "CartPole-v1", "-f", "logs", "-n", "100", "--no-render"]
    assert "Mean reward" in run(enjoy, tmp_path) or "Atari Episode" in run(enjoy, tmp_path)
    optimize = ["-optimize", "--n-trials", "1", "--sampler", "random", "--pruner", "none", "--n-evaluations", "1"]
    optimize += ["--seed", "0"]  # seeded, so that the sampled trial (and the test's time) repeats
    study = ["--storage", "study.log", "--study-name", "study"]
    command = [python, "-m", "rl_zoo3.train", "--algo", "ensemble_dfp", "--env", "CartPole-v1", "-n", "600"]
    assert "Number of finished trials:  1" in run([*command, *optimize, *study, *FAST_ZOO], tmp_path)


def test_the_distributed_extra_tunes_on_postgresql(tmp_path, wheel, postgres_url):
    import uuid

    import optuna

    python = fresh_venv(tmp_path, wheel, "distributed")
    study_name = f"sb3-dfp-install-{uuid.uuid4().hex[:8]}"
    optimize = ["-optimize", "--n-trials", "1", "--sampler", "random", "--pruner", "none", "--n-evaluations", "1"]
    optimize += ["--seed", "0"]  # as above
    command = [python, "-m", "rl_zoo3.train", "--algo", "dfp", "--env", "CartPole-v1", "-n", "600", *optimize]
    try:
        run([*command, "--storage", postgres_url, "--study-name", study_name, *FAST_ZOO], tmp_path)
        trials = optuna.load_study(study_name=study_name, storage=postgres_url).trials
        assert [trial.state for trial in trials] == [optuna.trial.TrialState.COMPLETE]
    finally:
        optuna.delete_study(study_name=study_name, storage=postgres_url)


def test_the_vizdoom_extra_plays(tmp_path, wheel):
    python = fresh_venv(tmp_path, wheel, "vizdoom")
    code = (
        "import gymnasium as gym, sb3_dfp; env = gym.make('VizdoomDFP-HealthGathering-v1'); obs, _ = env.reset(seed=0); "
        "obs, *_ = env.step(0); print(obs['observation'].shape, obs['measurements'])"
    )
    assert run([python, "-c", code], tmp_path).startswith("(84, 84, 1)")


def test_the_box2d_extra_trains_lunar_lander_through_the_zoo(tmp_path, wheel):
    python = fresh_venv(tmp_path, wheel, "zoo,box2d")
    output = run([python, "-m", "rl_zoo3.train", "--algo", "dfp", "--env", "LunarLander-v3", "-n", "300", *FAST_ZOO], tmp_path)
    assert (
        "sb3_dfp/hyperparams/dfp.yml" in output
        and (tmp_path / "logs" / "dfp" / "LunarLander-v3_1" / "LunarLander-v3.zip").exists()
    )


def test_the_tests_extra_runs_tests(tmp_path, wheel):
    python = fresh_venv(tmp_path, wheel, "tests")
    output = run(
        [python, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(REPOSITORY / "tests" / "test_buffers.py")], tmp_path
    )
    assert " passed" in output and "failed" not in output
