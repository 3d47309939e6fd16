# Sourced by ./poleharness and ./run-tests: create or reuse .venv and install the project into it.
# Usage: ensure_venv EXTRAS   (EXTRAS is "" for the runtime, "dev" for tests and benchmarks);
#        ensure_browser       (the page tests' chromium and chromedriver, tests/helpers/browser.py)
# Dependencies are installed at the versions of constraints.txt (those the shipped results used).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"

ensure_venv() {
  local extras="$1" python="${PYTHON:-python3}" want have=""
  if ! "$python" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null; then
    echo "poleharness needs Python >= 3.11 (set PYTHON=/path/to/python3.11)" >&2
    exit 2
  fi
  want="$(cat "$ROOT/pyproject.toml" "$ROOT/constraints.txt" | sha256sum | cut -c1-16) extras=${extras}"
  [ -f "$VENV/.installed" ] && have="$(cat "$VENV/.installed")"
  # A dev install also serves the runtime; anything else that differs means (re)install.
  if [ -x "$VENV/bin/python" ] && { [ "$have" = "$want" ] || { [ -z "$extras" ] && [ "${have% *}" = "${want% *}" ]; }; }; then
    return 0
  fi
  echo "poleharness: setting up $VENV (first run, or pyproject.toml changed)..." >&2
  [ -x "$VENV/bin/python" ] || "$python" -m venv "$VENV"
  local target="$ROOT" log="$VENV/install.log"
  [ -n "$extras" ] && target="$ROOT[$extras]"
  if ! { "$VENV/bin/python" -m pip install --upgrade pip && "$VENV/bin/python" -m pip install -c "$ROOT/constraints.txt" -e "$target"; } >"$log" 2>&1; then
    tail -n 30 "$log" >&2
    echo "poleharness: installing into $VENV failed (full log: $log)" >&2
    exit 1
  fi
  echo "$want" > "$VENV/.installed"
}

ensure_browser() {
  command -v chromium >/dev/null && command -v chromedriver >/dev/null && return 0
  if [ "$(id -u)" != 0 ]; then
    echo "poleharness: the page tests need Debian's chromium and chromium-driver: sudo apt-get install chromium chromium-driver" >&2
    exit 2
  fi
  echo "poleharness: installing Debian's chromium and chromium-driver for the page tests..." >&2
  if ! { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver; } \
      >"$VENV/apt.log" 2>&1; then
    tail -n 20 "$VENV/apt.log" >&2
    echo "poleharness: installing chromium failed (full log: $VENV/apt.log)" >&2
    exit 1
  fi
}
