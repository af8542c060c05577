import os

import pytest
import torch as th
from postgres import DEFAULT_URL, answers, find_binaries, throwaway_server

# The test networks are small: more threads only add synchronisation (and contend on 2 cores)
th.set_num_threads(1)


@pytest.fixture(scope="session")
def postgres_url():
    """The URL of a PostgreSQL database for the distributed-tuning tests (see tests/postgres.py)."""
    if answers(5432):
        yield DEFAULT_URL
        return
    binaries = find_binaries()
    if binaries is None:
        # In CI the distributed tests must run: no server and no binaries is a failure there
        if os.environ.get("CI"):
            pytest.fail("No PostgreSQL server answers on 127.0.0.1:5432 and no PostgreSQL binaries are installed.")
        pytest.skip("No PostgreSQL server on 127.0.0.1:5432 and no PostgreSQL binaries (initdb, pg_ctl) to start one.")
    with throwaway_server(binaries) as url:
        yield url
