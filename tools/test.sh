#!/usr/bin/env bash
# The whole check: lint, types, tests. Assumes tools/install.sh has run.
set -euo pipefail
cd "$(dirname "$0")/.."
.venv/bin/ruff check daemon firmware_io checkedtoml tests tools
.venv/bin/mypy
.venv/bin/python -m pytest -q "$@"
