#!/usr/bin/env bash
# mypy on segue/ with the configuration in pyproject.toml ([tool.mypy]: strict on the ROS-free
# core, lenient in the ROS shells, a list of known errors to fix). Runs from the repository root;
# needs no build (segue._core and the ROS messages are untyped imports). Extra arguments go to
# mypy, e.g. `scripts/typecheck.sh segue/grid.py`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
command -v mypy >/dev/null || { echo "typecheck: mypy is not installed (scripts/setup_deps.sh installs Debian's mypy)" >&2; exit 1; }
exec mypy "$@"
