#!/usr/bin/env bash
# lumiscape as `pip install .` users and Dask workers get it: build the wheel, install it into a
# fresh virtual environment outside the checkout, and from another folder render the default
# scene and run one study step on a local Dask worker.
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$repo/.venv/bin/python" -m pip wheel -q --no-deps -w "$work/dist" "$repo"
"${PYTHON:-python3}" -m venv "$work/venv"
"$work/venv/bin/python" -m pip install -q "$work"/dist/lumiscape-*.whl
cd "$work"
venv/bin/lumiscape --help >/dev/null
venv/bin/lumiscape render "$repo/scenes/default.toml" --width 32 --height 24 --quality draft --quiet -o render.png
venv/bin/lumiscape study "$repo/scenes/default.toml" --grid ground:-20,-20,20,20,3,3,0.05 --date 2026-12-21 \
    --from 12:00 --to 12:30 --step 30min --workers 1 -o study.csv 2>/dev/null
test -s render.png && test "$(wc -l < study.csv)" -eq 10
echo "wheel: installed in a fresh venv, rendered and ran a study step from another folder" >&2
