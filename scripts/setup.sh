#!/usr/bin/env bash
# Set up ewip-bullet on a fresh machine: system tools, a virtual environment, the package.
# Idempotent; safe to re-run.
set -euo pipefail
cd "$(dirname "$0")/.."

# Debian packages the tests use: check_urdf (URDF validation) from liburdfdom-tools, and chromium, the
# headless browser that loads the results pages (driven by Playwright, a test extra; nothing downloaded).
apt=()
command -v check_urdf >/dev/null 2>&1 || apt+=(liburdfdom-tools)
command -v chromium >/dev/null 2>&1 || apt+=(chromium)
if [ ${#apt[@]} -gt 0 ]; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${apt[@]}" >/dev/null
  else
    echo "note: cannot apt-get install ${apt[*]} (not root, or no apt-get); the tests that need them will be skipped" >&2
  fi
fi

PYTHON=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
# torch first and pinned: this release's CPU wheel. Left to the resolver, a plain
# `torch` requirement pulls a multi-GB CUDA build.
.venv/bin/pip install -q --disable-pip-version-check torch==2.13.0
.venv/bin/pip install -q --disable-pip-version-check -e ".[test]"
