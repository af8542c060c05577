SHELL=/bin/bash
LINT_PATHS=sb3_dfp/ tests/ benchmarks/ docs/reports/diagnostics/ setup.py sb3_dfp_zoo_hook.py

pytest:
	python -m pytest tests

pytest-fast:
	python -m pytest tests -m "not slow"

# The fast loop: everything but the integration tests (zoo commands, installs, PostgreSQL, notebook, README)
pytest-unit:
	python -m pytest tests -m "not integration"

# The stateful call-sequence test at its large size (the suite runs a few sequences)
call-sequences:
	CALL_SEQUENCES_EXAMPLES=300 CALL_SEQUENCES_STEPS=25 python -m pytest tests/test_call_sequences.py -n 0 --hypothesis-show-statistics

# docs/benchmark.md and the tables of the README and the algorithm pages: the runs docs/results/benchmark/
# does not hold yet are trained first (all of them: hours on 2 cores)
benchmark:
	python benchmarks/zoo_benchmark.py train
	python benchmarks/zoo_benchmark.py table

type:
	mypy sb3_dfp sb3_dfp_zoo_hook.py

lint:
	# stop the build if there are Python syntax errors or undefined names
	ruff check ${LINT_PATHS} --select=E9,F63,F7,F82 --output-format=full
	# the full rule set
	ruff check ${LINT_PATHS}

format:
	ruff check ${LINT_PATHS} --select I --fix
	ruff format ${LINT_PATHS}

check-codestyle:
	ruff check ${LINT_PATHS}
	ruff format --check ${LINT_PATHS}

# The documentation site, warnings as errors, and its examples run as doctests
docs:
	python docs/map_pictures.py
	sphinx-build -W --keep-going -q -b html docs docs/_build/html
	sphinx-build -W --keep-going -q -b doctest docs docs/_build/doctest

commit-checks: format type lint pytest

.PHONY: pytest pytest-fast pytest-unit call-sequences benchmark type lint format check-codestyle docs commit-checks
