#!/usr/bin/env bash
# One-time set-up on a fresh machine: a venv with the CPU build of torch and the package
# (editable, with test tools), plus the browser-test tools when this machine can have them.
set -euo pipefail
cd "$(dirname "$0")"
PY="${PYTHON:-python3}"
[ -d .venv ] || "$PY" -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip >/dev/null
# torch==2.13.0 first: it is the CPU build this machine keeps on disk; the range in
# pyproject.toml is then already satisfied and pip never downloads a 5 GB CUDA build
python -m pip install -q torch==2.13.0
python -m pip install -q -e ".[dev]"
# browser test (headless Chromium through playwright-core); optional for running the product
if command -v npm >/dev/null 2>&1; then
  npm ci --silent --no-audit --no-fund >/dev/null 2>&1 || npm install --silent --no-audit --no-fund >/dev/null 2>&1 || \
    echo "setup: npm install failed; the browser test will be skipped"
fi
if [ ! -x /usr/bin/chromium ] && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) || \
    echo "setup: could not install Debian's chromium; the browser test will be skipped"
fi
echo "setup: done (activate with: . .venv/bin/activate)"
