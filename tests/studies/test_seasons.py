"""Seasons (paper §5-§6, Figs. 6-7): same altitude on other dates, each month's P."""
import pytest

from lumiscape.cli import main

pytestmark = pytest.mark.gl

SCENE = """
[site]
latitude = 35.68
longitude = 139.77
time = "2026-01-21T12:00:00+09:00"
[atmosphere]
monthly_P = [0.80, 0.78, 0.75, 0.71, 0.68, 0.65, 0.62, 0.63, 0.67, 0.72, 0.76, 0.79]
[camera]
position = [-70.0, -90.0, 35.0]
look_at = [5.0, 5.0, 0.0]
width = 48
height = 36
[generate]
polygons = 2500
seed = 3
"""


def test_season_sheet_and_colours(tmp_path, capsys, gl_backend):
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE)
    out = tmp_path / "season"
    assert main(["season", str(scene), "--dates", "2026-07-21", "2026-04-21", "-o", str(out), "--gl", gl_backend, "--quiet"]) == 0
    text = capsys.readouterr().out
    alts = [float(line.split("altitude ")[1].split()[0]) for line in text.splitlines() if "altitude" in line]
    assert len(alts) == 3 and max(alts) - min(alts) < 0.01
    assert "P 0.620" in text and "P 0.710" in text and "07:56" in text  # April's equal altitude: 07:56, not 08:06
    for name in ("sheet.png", "colours.csv", "season_2026-01-21.png", "season_2026-07-21.png", "season_2026-04-21.png"):
        assert (out / name).stat().st_size > 0
    rows = [r.split(",") for r in (out / "colours.csv").read_text().strip().splitlines()[1:]]
    lux = {(r[0], r[1]): float(r[9]) for r in rows}
    ratio = {(r[0], r[1]): float(r[7]) for r in rows}
    excess = {(r[0], r[1]): int(r[8]) for r in rows}
    dates = ("2026-01-21", "2026-04-21", "2026-07-21")
    for point in {r[0] for r in rows}:
        jan, apr, jul = (lux[(point, d)] for d in dates)
        if point.startswith("sun"):
            assert jan > apr > jul  # a larger direct share in winter: sunlit points brighter
            j, a, u = (ratio[(point, d)] for d in dates)
            assert j < a < u  # ... and whiter (less blue light for the same red) in winter
        else:
            assert jan < apr < jul  # shade brighter in summer (more skylight)
            j, a, u = (excess[(point, d)] for d in dates)
            assert j <= a <= u and j < u  # ... and, at one exposure, bluer to the eye


def test_season_bad_date(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE)
    assert main(["season", str(scene), "--dates", "21/07/2026", "-o", str(tmp_path / "o")]) == 2
    assert "--dates" in capsys.readouterr().err
