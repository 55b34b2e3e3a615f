#!/usr/bin/env bash
# One command from a fresh Debian machine to a working lumiscape:
#   bash scripts/setup.sh render   # install, then render scenes/default.toml to out/default.png
#   bash scripts/setup.sh test     # install, then run the tests (those that need GL on EGL and on OSMesa)
# It installs Mesa's EGL, OSMesa and llvmpipe (apt) and a virtual environment in .venv (pip).
set -euo pipefail
cd "$(dirname "$0")/.."
action="${1:-render}"

need_apt=()
for pkg in python3 python3-venv libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6; do
    dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need_apt+=("$pkg")
done
if [ "${#need_apt[@]}" -gt 0 ]; then
    SUDO=""
    [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    echo "setup: installing ${need_apt[*]}" >&2
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi

PY="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
if ! .venv/bin/python -c "import lumiscape.shaders, moderngl, pytest, hypothesis, distributed" 2>/dev/null; then
    .venv/bin/python -m pip install -q --upgrade pip
    .venv/bin/python -m pip install -q -e ".[test]"
fi

case "$action" in
    render)
        mkdir -p out
        .venv/bin/lumiscape render scenes/default.toml -o out/default.png --stats out/default_stats.json
        echo "setup: wrote out/default.png and out/default_stats.json" >&2
        ;;
    test)
        status=0
        # Tests that need no GL run once, with GL switched off: one that starts a context after
        # all fails naming the backend 'off' (it must be marked `gl`, see tests/conftest.py).
        echo "=== tests without GL" >&2
        LUMISCAPE_GL=off .venv/bin/python -m pytest -q -p no:cacheprovider -m "not gl" || status=1
        for backend in egl osmesa; do
            echo "=== GL tests on backend: $backend" >&2
            LUMISCAPE_GL="$backend" .venv/bin/python -m pytest -q -p no:cacheprovider -m gl || status=1
        done
        echo "=== the wheel in a fresh virtual environment" >&2
        bash scripts/check_wheel.sh || status=1
        exit "$status"
        ;;
    *)
        echo "usage: bash scripts/setup.sh [render|test]" >&2
        exit 2
        ;;
esac
