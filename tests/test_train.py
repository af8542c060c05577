import subprocess
import sys

import pytest


@pytest.mark.parametrize("env_id", ["MountainCar-v0", "CartPole-v1"])
def test_main_job_trains_and_reports_an_evaluation(env_id, tmp_path):
    command = [sys.executable, "-m", "sb3_dfp.train", "--env", env_id, "--n-timesteps", "1200", "--eval-episodes", "2"]
    result = subprocess.run(
        [*command, "-v", "0", "--save-path", str(tmp_path / "model")], capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr
    assert f"{env_id}: mean reward" in result.stdout
    assert (tmp_path / "model.zip").exists()
