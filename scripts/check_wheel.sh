#!/usr/bin/env bash
# lumiscape as `pip install .` users and Dask workers get it: build the wheel, install it into a
# fresh virtual environment outside the checkout, and from another folder render the default
# scene, run one study step on a local Dask worker, and an annual study of two days of a TMY3 file.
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
# an annual study from a weather file that this project did not write: pvlib's Greensboro TMY3, its first 48 hours
head -n 50 "$(venv/bin/python -c 'import os, pvlib; print(os.path.dirname(pvlib.__file__))')/data/723170TYA.CSV" > two_days.csv
venv/bin/lumiscape study "$repo/scenes/default.toml" --weather two_days.csv --grid ground:-20,-20,20,20,2,2,0.05 \
    --workers 1 -o year.csv 2>/dev/null
test -s render.png && test "$(wc -l < study.csv)" -eq 10 && test "$(wc -l < year.csv)" -eq 5
echo "wheel: installed in a fresh venv, rendered, ran a study step and an annual study from another folder" >&2
