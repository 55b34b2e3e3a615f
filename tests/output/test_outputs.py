"""A run's outputs: written whole or not at all, one message and exit status 3 when a write fails
(issue: hardening). The full-disk cases write into a 64 KiB tmpfs (they need root to mount it)."""
import subprocess
import uuid
from pathlib import Path

import numpy as np
import pytest

from lumiscape.cli import main

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "scenes" / "default.toml"
SMALL = ["--width", "320", "--height", "240", "--quality", "draft", "--set", "generate.polygons=800", "--quiet"]


@pytest.fixture
def full_disk(tmp_path):
    """A folder on a 64 KiB tmpfs, nearly full."""
    mount = tmp_path / f"full_{uuid.uuid4().hex[:6]}"
    mount.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)], capture_output=True)
    if r.returncode != 0:
        pytest.skip("cannot mount a tmpfs here (not root)")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True)


def fill(folder, leave=8192):
    """Fill the tmpfs under `folder` but for about `leave` bytes."""
    import os

    st = os.statvfs(folder)
    (folder / "filler").write_bytes(b"x" * max(st.f_bavail * st.f_frsize - leave, 0))


def _one_line_error(err, path):
    lines = [line for line in err.strip().splitlines() if line]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert str(path) in lines[0] and "No space left on device" in lines[0], lines[0]


@pytest.mark.gl
@pytest.mark.parametrize("suffix", [".png", ".exr"])
def test_full_disk_image_fails_and_keeps_the_old_file(full_disk, capsys, suffix):
    out = full_disk / f"img{suffix}"
    out.write_bytes(b"old image")
    fill(full_disk)
    assert main(["render", str(DEFAULT), "-o", str(out)] + SMALL) == 3
    _one_line_error(capsys.readouterr().err, out)
    assert out.read_bytes() == b"old image"
    assert sorted(p.name for p in full_disk.iterdir()) == ["filler", out.name]  # no temporary file left


@pytest.mark.gl
def test_stats_failure_leaves_the_image_unreplaced(tmp_path, full_disk, capsys):
    image, stats = tmp_path / "img.png", full_disk / "stats.json"
    image.write_bytes(b"old image")
    fill(full_disk, leave=0)
    assert main(["render", str(DEFAULT), "-o", str(image), "--stats", str(stats)] + SMALL) == 3
    err = capsys.readouterr().err
    assert str(stats) in err and err.count("\n") == 1
    assert image.read_bytes() == b"old image"
    assert not stats.exists() and sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


@pytest.mark.gl
def test_full_disk_csv_and_json(tmp_path, full_disk, capsys):
    out = full_disk / "points.csv"
    fill(full_disk)
    args = ["irradiance", str(DEFAULT), "--grid", "ground:-50,-50,50,50,60,60", "--quality", "draft",
            "--set", "generate.polygons=800", "-o", str(out)]
    assert main(args) == 3
    _one_line_error(capsys.readouterr().err, out)
    assert not out.exists()


def test_output_unit_renames_all_or_nothing(tmp_path):
    from lumiscape.output import OutputError, atomic_path, output_unit

    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_text("old a")
    with pytest.raises(RuntimeError):
        with output_unit():
            with atomic_path(a) as tmp:
                tmp.write_text("new a")
            assert a.read_text() == "old a"  # not yet: the unit is not complete
            raise RuntimeError("the second output failed")
    assert a.read_text() == "old a" and list(tmp_path.iterdir()) == [a]
    with output_unit():
        for p in (a, b):
            with atomic_path(p) as tmp:
                tmp.write_text("new")
    assert a.read_text() == b.read_text() == "new"
    with pytest.raises(OutputError, match="nope"):
        with atomic_path(tmp_path / "nope" / "x.txt"):
            pass


def test_damaged_step_cache_is_recomputed_and_said(tmp_path, capsys):
    from lumiscape.studies.study import Study

    study = Study.__new__(Study)
    study.cache_dir = tmp_path
    study.fingerprint = "f"

    class Setup:
        points = np.zeros((3, 3))

    study.setup = Setup()
    study._step_key = lambda index: f"s{index}"
    good = {"E": np.arange(3.0)}
    study._save(0, good)
    assert np.array_equal(study._load_cached(0)["E"], good["E"])
    data = study._cache_file(0).read_bytes()
    study._cache_file(0).write_bytes(data[: len(data) // 2])  # truncated: a BadZipFile before
    assert study._load_cached(0) is None
    assert "damaged" in capsys.readouterr().err


@pytest.mark.parametrize("key", ["render.N1", "generate.polygons", "camera.height", "render.supersample"])
def test_infinite_integers_name_key_and_value(tmp_path, capsys, key):
    out = tmp_path / "x.png"
    assert main(["render", str(DEFAULT), "-o", str(out), "--set", f"{key}=inf"]) == 2
    err = capsys.readouterr().err
    assert key.split(".")[1] in err and "inf" in err and "Traceback" not in err and err.count("\n") == 1
    assert not out.exists()
