#!/usr/bin/env bash
# `make dist-check`: build the sdist and the wheel, install each into a fresh virtual environment
# in a temporary directory and run a smoke test there (outside the source tree).
# Usage: tools/dist_check.sh PYTHON   (a Python with the `build` package; see the `dist` extra)
set -euo pipefail

PY=${1:-python3}
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
TMP=$(mktemp -d "${TMPDIR:-/tmp}/pwlreduce-dist.XXXXXX")
trap 'rm -rf "$TMP"' EXIT

echo "==> build (sdist, then the wheel from the sdist) into $TMP/dist"
"$PY" -m build --outdir "$TMP/dist" "$ROOT" > "$TMP/build.log" 2>&1 || { tail -30 "$TMP/build.log"; exit 1; }
WHEEL=$(ls "$TMP"/dist/pwlreduce-*.whl)
SDIST=$(ls "$TMP"/dist/pwlreduce-*.tar.gz)
VERSION=$("$PY" -c "import sys, tomllib; print(tomllib.load(open(sys.argv[1], 'rb'))['project']['version'])" "$ROOT/pyproject.toml")

smoke() {  # $1: label
    local bin="$TMP/venv/bin"
    (
        cd "$TMP/work"
        got=$("$bin/pwlreduce" --version)
        [ "$got" = "pwlreduce $VERSION" ] || { echo "$1: --version printed '$got', expected 'pwlreduce $VERSION'"; exit 1; }
        "$bin/python" -c "import pwlreduce, sys; sys.exit(pwlreduce.__version__ != '$VERSION')"
        "$bin/python" -m pwlreduce.examples mixed_switch.toml > /dev/null
        "$bin/python" -c "import sys; from pwlreduce.reproduce._step import paper_claims; sys.exit(len(paper_claims()) < 40)"
        "$bin/pwlreduce" derive --system mixed_switch.toml --json > derive.json
        "$bin/pwlreduce" frc bilinear-stiffness --variant max --omega 1.0:1.2:0.1 --out x.csv
        [ "$(wc -l < x.csv)" -ge 4 ] || { echo "$1: x.csv has too few lines"; exit 1; }
        echo "$1: ok ($got; frc wrote $(($(wc -l < x.csv) - 1)) rows)"
    )
}

echo "==> fresh venv, install the wheel"
"$PY" -m venv "$TMP/venv"
mkdir -p "$TMP/work"
"$TMP/venv/bin/python" -m pip install -q "$WHEEL" > "$TMP/pip.log" 2>&1 || { tail -30 "$TMP/pip.log"; exit 1; }
smoke wheel

echo "==> the sdist over it (no dependencies again)"
"$TMP/venv/bin/python" -m pip install -q --force-reinstall --no-deps "$SDIST" >> "$TMP/pip.log" 2>&1 || { tail -30 "$TMP/pip.log"; exit 1; }
smoke sdist
echo "dist-check passed: $(basename "$WHEEL") $(basename "$SDIST")"
