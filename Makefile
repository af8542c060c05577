SHELL=/bin/bash
LINT_PATHS=sb3_dfp/ tests/ benchmarks/ setup.py sb3_dfp_zoo_hook.py

pytest:
	python -m pytest tests

pytest-fast:
	python -m pytest tests -m "not slow"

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

commit-checks: format type lint pytest

.PHONY: pytest pytest-fast type lint format check-codestyle commit-checks
