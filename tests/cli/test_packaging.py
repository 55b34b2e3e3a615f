"""What `pip install .` gives: the shaders inside the wheel, and a clean build (issue: hardening)."""
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_wheel_ships_every_shader_and_builds_without_warnings(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-v", "--no-deps", "-w", str(tmp_path), str(ROOT)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    log = r.stdout + r.stderr
    assert "Deprecat" not in log and "deprecat" not in log, [line for line in log.splitlines() if "eprecat" in line]
    wheel = next(tmp_path.glob("lumiscape-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    shaders = sorted(p.name for p in (ROOT / "shaders").iterdir() if p.suffix in (".vert", ".frag", ".comp", ".glsl"))
    assert shaders and all(f"lumiscape/shaders/{name}" in names for name in shaders)


def test_shaders_are_read_through_the_package(monkeypatch):
    from lumiscape.gpu import shaders

    monkeypatch.delenv("LUMISCAPE_SHADERS", raising=False)
    folder = shaders.shader_folder()
    assert (folder / "visible.vert").is_file()
    assert Path(str(folder)).resolve() == (ROOT / "shaders").resolve()
