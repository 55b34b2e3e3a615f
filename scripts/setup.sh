#!/usr/bin/env bash
# One command from a fresh Debian machine to a working lumiscape:
#   bash scripts/setup.sh render   # install, then render scenes/default.toml to out/default.png
#   bash scripts/setup.sh test     # install, then run the tests (those that need GL on EGL and on OSMesa)
#                                   # (three suites at once; LUMISCAPE_TEST_SERIAL=1 for one after another)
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
        # Three suites at once, each in its own process, temporary folder and log: the tests
        # that need no GL, with GL switched off (one that tries to start a context after all
        # fails: it must be marked `gl`, see tests/conftest.py), and the `gl` tests on EGL and
        # on OSMesa. A test is mostly one Python thread, so the three share the cores
        # (LUMISCAPE_TEST_SERIAL=1: one after another, with live output).
        status=0
        logs="$(mktemp -d "${TMPDIR:-/tmp}/lumiscape-tests.XXXXXX")"
        suites=("no-gl off not-gl" "egl egl gl" "osmesa osmesa gl")
        suite() {  # name, LUMISCAPE_GL, marker expression (not-gl: "not gl"); becomes pytest (exec)
            LUMISCAPE_GL="$2" exec .venv/bin/python -m pytest -q -p no:cacheprovider -m "${3/not-gl/not gl}" \
                --basetemp="$logs/$1.tmp"
        }
        if [ "${LUMISCAPE_TEST_SERIAL:-0}" = 1 ]; then
            for s in "${suites[@]}"; do
                set -- $s
                echo "=== tests: $1" >&2
                ( suite "$@" ) || status=1
            done
        else
            echo "=== tests: no-gl, egl and osmesa at once (logs in $logs)" >&2
            pids=()
            trap 'kill "${pids[@]}" 2>/dev/null; exit 130' INT TERM  # stop the suites too
            for s in "${suites[@]}"; do
                set -- $s
                suite "$@" > "$logs/$1.log" 2>&1 &  # (its pid is pytest's: the trap stops it)
                pids+=("$!")
            done
            k=0
            for s in "${suites[@]}"; do
                set -- $s
                code=0
                wait "${pids[$k]}" || code=$?
                k=$((k + 1))
                echo "=== tests: $1 (exit status $code)" >&2
                cat "$logs/$1.log"
                [ "$code" = 0 ] || status=1
            done
            trap - INT TERM
        fi
        rm -rf "$logs"/*.tmp
        echo "=== the wheel in a fresh virtual environment" >&2
        bash scripts/check_wheel.sh || status=1
        exit "$status"
        ;;
    *)
        echo "usage: bash scripts/setup.sh [render|test]" >&2
        exit 2
        ;;
esac
