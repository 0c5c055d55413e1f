#!/usr/bin/env bash
# Set up ewip-bullet on a fresh machine: system tools, a virtual environment, the package.
# Idempotent; safe to re-run.
set -euo pipefail
cd "$(dirname "$0")/.."

# check_urdf (URDF validation in the tests) comes from Debian's liburdfdom-tools.
if ! command -v check_urdf >/dev/null 2>&1; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq liburdfdom-tools >/dev/null
  else
    echo "note: check_urdf not found and cannot apt-get install liburdfdom-tools; its test will be skipped" >&2
  fi
fi

PYTHON=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
# torch first and pinned: this release's CPU wheel. Left to the resolver, a plain
# `torch` requirement pulls a multi-GB CUDA build.
.venv/bin/pip install -q --disable-pip-version-check torch==2.13.0
.venv/bin/pip install -q --disable-pip-version-check -e ".[test]"
