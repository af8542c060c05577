"""
What the tests share: the algorithms a behaviour is checked on (``MODEL_LIST``, as in sb3-contrib's
tests), small models on the two-goal corridor, CartPole measured by its return, the runner of the
subprocess tests, and a PostgreSQL server for the distributed-tuning tests: the one answering on
127.0.0.1:5432 when there is one (these machines and CI start it), else a throwaway server started
from the installed binaries, so that the README's test command passes on a fresh machine too.
"""

import glob
import os
import shutil
import socket
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv

from sb3_dfp import DFP, EnsembleDFP, MeasurementWrapper
from sb3_dfp.envs.corridor import TwoGoalCorridor, corridor_measurements

# The test networks are small: more threads only add synchronisation (and contend on 2 cores)
th.set_num_threads(1)

# The algorithms a behaviour that holds for both is checked on
MODEL_LIST = [DFP, EnsembleDFP]
SMALL_NET = dict(perception_arch=[16], measurement_arch=[16], goal_arch=[16], stream_arch=[32])
# For envs without a perception input (MountainCar, MeasurementWrapper(keep_observation=False))
NO_PERCEPTION_NET = dict(measurement_arch=[16], goal_arch=[16], stream_arch=[32])
# The RL Zoo's options that keep a run short
FAST_ZOO = ["--num-threads", "1", "--eval-episodes", "2", "--eval-freq", "1000"]
DEFAULT_POSTGRES_URL = "postgresql://postgres@127.0.0.1:5432/test"


def corridor_env(goal=None, goal_space=None, max_steps=30) -> gym.Env:
    """The two-goal corridor with its three measurements (green goals, blue goals, steps), for green by default."""
    if goal is None and goal_space is None:
        goal = (1.0, 0.0, 0.0)
    return MeasurementWrapper(
        TwoGoalCorridor(max_steps=max_steps), corridor_measurements, n_measurements=3, goal=goal, goal_space=goal_space
    )


def cart_pole_env(n_envs: int = 1, **wrapper_kwargs) -> VecEnv:
    """``n_envs`` CartPoles (seeded from 0) in a VecEnv, each measured by ``MeasurementWrapper(**wrapper_kwargs)``."""
    return make_vec_env("CartPole-v1", n_envs=n_envs, seed=0, wrapper_class=MeasurementWrapper, wrapper_kwargs=wrapper_kwargs)


def random_observations(n: int) -> dict[str, np.ndarray]:
    """A batch of corridor observations with random measurements and goals."""
    return {
        "measurements": np.random.randn(n, 3).astype(np.float32),
        "goal": np.random.randn(n, 3).astype(np.float32),
        "observation": np.random.randint(0, 7, size=n),
    }


def small_model(model_class: type[DFP] = DFP, env=None, **kwargs) -> DFP:
    """A small ``model_class`` model (DFP or EnsembleDFP) on the corridor that learns from its 50th step."""
    kwargs.setdefault("policy_kwargs", SMALL_NET)
    kwargs.setdefault("learning_starts", 50)
    kwargs.setdefault("batch_size", 16)
    return model_class("MlpPolicy", env if env is not None else corridor_env(), **kwargs)


def run(arguments: list[str], folder: Path, timeout: int = 600, environment: dict[str, str] | None = None) -> str:
    """Run a command in ``folder``: its standard output, or a failure with the end of both outputs."""
    result = subprocess.run(arguments, cwd=folder, capture_output=True, text=True, timeout=timeout, env=environment)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result.stdout


def zoo(command: str, *arguments: str, folder: Path) -> str:
    """Run an RL Zoo command (``python -m rl_zoo3.<command>``) in ``folder``: its standard output."""
    return run([sys.executable, "-m", f"rl_zoo3.{command}", *arguments], folder)


def _answers(port: int, host: str = "127.0.0.1") -> bool:
    with socket.socket() as connection:
        connection.settimeout(1.0)
        return connection.connect_ex((host, port)) == 0


def find_postgres_binaries() -> Path | None:
    """The folder of ``initdb`` and ``pg_ctl``: on the PATH, or Debian's /usr/lib/postgresql/<version>/bin."""
    on_path = shutil.which("initdb")
    if on_path and shutil.which("pg_ctl"):
        # (a link on the PATH leads to the folder with the other binaries, createdb among them)
        return Path(on_path).resolve().parent
    debian = sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"))
    return Path(debian[-1]).parent if debian else None


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@contextmanager
def throwaway_postgres_server(binaries: Path) -> Iterator[str]:
    """Start a server in a temporary folder on a free port (trust auth), yield its URL, then stop it."""
    # PostgreSQL refuses to run as root: run it as the postgres user then
    as_user = ["runuser", "-u", "postgres", "--"] if os.geteuid() == 0 else []
    folder = Path(tempfile.mkdtemp(prefix="sb3-dfp-postgres-"))
    if as_user:
        shutil.chown(folder, "postgres")
    data, port = folder / "data", _free_port()
    try:
        subprocess.run(
            [*as_user, binaries / "initdb", "-D", data, "-U", "postgres", "--auth=trust"], check=True, capture_output=True
        )
        options = f"-p {port} -k {folder} -c listen_addresses=127.0.0.1"
        start = [*as_user, binaries / "pg_ctl", "-D", data, "-o", options, "-l", folder / "log", "-w", "start"]
        subprocess.run(start, check=True, capture_output=True)
        try:
            subprocess.run(
                [*as_user, binaries / "createdb", "-h", "127.0.0.1", "-p", str(port), "-U", "postgres", "test"], check=True
            )
            yield f"postgresql://postgres@127.0.0.1:{port}/test"
        finally:
            subprocess.run([*as_user, binaries / "pg_ctl", "-D", data, "-m", "immediate", "stop"], capture_output=True)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(scope="session")
def postgres_url():
    """The URL of a PostgreSQL database for the distributed-tuning tests."""
    if _answers(5432):
        yield DEFAULT_POSTGRES_URL
        return
    binaries = find_postgres_binaries()
    if binaries is None:
        # In CI the distributed tests must run: no server and no binaries is a failure there
        if os.environ.get("CI"):
            pytest.fail("No PostgreSQL server answers on 127.0.0.1:5432 and no PostgreSQL binaries are installed.")
        pytest.skip("No PostgreSQL server on 127.0.0.1:5432 and no PostgreSQL binaries (initdb, pg_ctl) to start one.")
    with throwaway_postgres_server(binaries) as url:
        yield url


@pytest.fixture
def postgres_binaries() -> Path:
    """The installed PostgreSQL binaries, which the throwaway server needs (a failure without them)."""
    binaries = find_postgres_binaries()
    if binaries is None:
        pytest.fail("PostgreSQL's binaries (initdb, pg_ctl) are needed: apt install postgresql")
    return binaries
