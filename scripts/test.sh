#!/usr/bin/env bash
# The whole test suite: set-up (idempotent), ruff lint + format check, mypy (config: pyproject.toml
# [tool.mypy]), then pytest (tests/ and every package's test/).  Extra arguments go to pytest.
# Exit code 5 (no tests) is a failure.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
scripts/setup.sh
# shellcheck disable=SC1091
. scripts/env.sh
echo "[test] ruff check"; ruff check .
echo "[test] ruff format --check"; ruff format --check .
echo "[test] mypy"; mypy
echo "[test] pytest"
set +e
python -m pytest "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then echo "[test] pytest collected no tests: failing" >&2; exit 1; fi
exit "$rc"
