#!/usr/bin/env bash
# Build the docs site (doc/) into build/docs/html with warnings as errors: `make docs`.
#
# Run inside tools/with_ros.sh, so that autodoc imports the installed package with rclpy.  In
# a venv, the pinned Sphinx and extensions (requirements-docs.txt) are installed into it once
# per change of that file; with a system ROS, they must be installed already.  The API pages
# (doc/_api) are generated afresh every time, so that they follow the package's modules.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

if [ -n "${VIRTUAL_ENV:-}" ]; then
  stamp="$VIRTUAL_ENV/.requirements-docs.txt"
  if ! cmp -s requirements-docs.txt "$stamp"; then
    echo "[docs] installing the pinned Sphinx and extensions (requirements-docs.txt)" >&2
    python3 -m pip install --quiet --disable-pip-version-check -r requirements-docs.txt
    cp requirements-docs.txt "$stamp"
  fi
elif ! python3 -c 'import sphinx, myst_parser' 2>/dev/null; then
  echo "[docs] Sphinx or myst-parser missing: pip install -r requirements-docs.txt" \
    "(or pip install .[docs]) in the Python that runs ROS" >&2
  exit 2
fi
rm -rf doc/_api
exec python3 -m sphinx -W --keep-going -q -b html doc build/docs/html "$@"
