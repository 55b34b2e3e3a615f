"""Fuzz: wrong values in every key of the scene schema and every command-line option (issue:
hardening). Each must end in exit status 2 with one line on stderr that names the key or
option, no traceback, no output file, and an existing output left untouched."""
import json
import math

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from lumiscape.cli import main
from lumiscape.scene.loader import KNOWN_KEYS
from lumiscape.sky.weather import pvlib_data_file

SITE = {"latitude": 35.0, "longitude": 135.0, "time": "2026-06-21T12:00:00+09:00", "elevation": 10.0,
        "timezone": "Asia/Tokyo", "name": "here", "weather": str(pvlib_data_file("723170TYA.CSV"))}
#: A valid value of every key, by table: a wrong value is one of another kind.
VALID = {
    "site": SITE,
    "atmosphere": {"model": "single-scattering", "P": 0.8, "monthly_P": [0.8] * 12, "type": 12, "zenith_radiance": 100.0,
                   "horizontal_irradiance": 100.0, "direct_normal_Wm2": 800.0, "wavelengths_nm": [680.0, 550.0, 440.0],
                   "band_irradiance_Wm2": [400.0, 450.0, 500.0], "aerosol_scattering": [1e-5, 1e-5, 1e-5],
                   "aerosol_single_scattering_albedo": 0.9, "aerosol_asymmetry": 0.7, "rayleigh_scale_height_m": 8000.0,
                   "aerosol_scale_height_m": 1200.0, "seasonal_correction": True},
    "camera": {"position": [10.0, 10.0, 10.0], "look_at": [0.0, 0.0, 0.0], "up": [0.0, 0.0, 1.0], "fov_deg": 50.0,
               "width": 8, "height": 6, "path": [{"position": [10.0, 10.0, 10.0]}]},
    "render": {"N1": 5, "Nc": 1, "N2": 3, "N3": 3, "box_half_width": 1.0, "side_rule": "energy", "subcells": 2, "sky_table": 65,
               "supersample": 1, "method": "proposed", "limb_darkening": False, "exposure": 1.0, "ground_albedo": 0.2,
               "behind_surface": True, "small_node": True, "cplanes": True, "cplane_spacing": 0.0, "framebuffer_size": 1024,
               "effects": {"specular": True}, "point_stride": 1, "point_lattice": 1, "interpolation": "strict", "interpolation_basis": "total",
               "small_node_factor": 1.0,
               "near_first": True, "near_distance": 0.0, "triangle_cull": True, "overlap": True,
               "sample_weights": True},
    "generate": {"kind": "landscape", "polygons": 300, "seed": 1, "extent": 50.0},
    "material": {"name": "stone", "diffuse": [0.5, 0.5, 0.5], "specular": 0.1, "shininess": 20.0},
    "object": {"name": "b", "primitive": "box", "size": [1.0, 1.0, 1.0], "group": "a/b", "material": "stone",
               "materials": {"box": "stone"},
               "translate": [0.0, 0.0, 0.5], "rotate_deg": [0.0, 0.0, 10.0], "scale": 1.0, "up_axis": "z", "moving": False},
}
#: Keys whose wrong values need a context the generic fuzz does not build (checked elsewhere):
#: mesh / vertices / triangles / matrix / path_translate (tests/cli/test_bad_input.py: files,
#: indices, NaN; path_translate needs moving = true and a camera path).
SKIP = {("object", "mesh"), ("object", "vertices"), ("object", "triangles"), ("object", "matrix"),
        ("object", "path_translate")}
KEYS = sorted((t, k) for t, keys in KNOWN_KEYS.items() for k in keys if (t, k) not in SKIP)


def test_every_key_has_a_valid_example():
    assert {(t, k) for t, k in KEYS} <= {(t, k) for t, v in VALID.items() for k in v}


def _toml(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, (int, str)):
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")  # TOML escapes DEL too
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return "{" + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + "}"


def _scene_text(table, key, value):
    body = {t: dict(v) for t, v in VALID.items()}
    for t in ("atmosphere", "generate"):
        if t != table:
            body.pop(t)
    body["render"] = {"N1": 5, "Nc": 1, "N2": 3, "N3": 3, "supersample": 1} if table != "render" else \
        {**{"N1": 5, "Nc": 1, "N2": 3, "N3": 3, "supersample": 1}, key: value}
    body["camera"] = {k: VALID["camera"][k] for k in ("position", "look_at", "width", "height")}
    body["site"] = {k: SITE[k] for k in ("latitude", "longitude", "time")}
    if table in ("site", "camera", "atmosphere", "generate"):
        body[table] = {**({k: VALID[table][k] for k in body.get(table, {})} if table in ("site", "camera") else {}),
                       key: value}
    if table == "atmosphere" and key in ("zenith_radiance", "horizontal_irradiance", "type", "direct_normal_Wm2"):
        body["atmosphere"]["model"] = "cie-general"
    lines = []
    for t in ("site", "atmosphere", "camera", "render", "generate"):
        if t in body:
            lines.append(f"[{t}]")
            lines += [f"{k} = {_toml(v)}" for k, v in body[t].items()]
    material = dict(VALID["material"], **({key: value} if table == "material" else {}))
    obj = dict(VALID["object"], **({key: value} if table == "object" else {}))
    lines.append("[[material]]")
    lines += [f"{k} = {_toml(v)}" for k, v in material.items()]
    lines.append("[[object]]")
    lines += [f"{k} = {_toml(v)}" for k, v in obj.items()]
    return "\n".join(lines) + "\n"


def _kind(value):
    return "bool" if isinstance(value, bool) else "number" if isinstance(value, (int, float)) else type(value).__name__


WRONG = {
    "number": st.one_of(st.text(min_size=1, max_size=8), st.just(True), st.just([1.0, 2.0]), st.just({"a": 1}),
                        st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308])),
    "bool": st.one_of(st.text(max_size=6), st.integers(-3, 3), st.just([True]), st.just(0.5)),
    "str": st.one_of(st.integers(-10, 10), st.floats(allow_nan=True), st.just([1, 2]), st.just(True),
                     st.just("\u0000"), st.text(alphabet="%$#!?", min_size=1, max_size=6)),
    "list": st.one_of(st.text(min_size=1, max_size=6), st.just([]), st.just([math.nan, 1.0, 2.0]),
                      st.just(["a", "b", "c"]), st.just([1e308, -1e308, math.inf]), st.just(True)),
    "dict": st.one_of(st.text(min_size=1, max_size=6), st.just({"bogus": True}), st.just({"specular": "sometimes"}),
                      st.integers()),
}
#: String keys whose any string is fine: their wrong values are other kinds only.
FREE_TEXT = {("site", "name"), ("object", "name"), ("material", "name"), ("object", "group"), ("object", "material")}


@st.composite
def wrong_entries(draw):
    table, key = draw(st.sampled_from(KEYS))
    kind = _kind(VALID[table][key])
    value = draw(WRONG[kind])
    if kind == "str" and (table, key) in FREE_TEXT and isinstance(value, str):
        value = 12345
    return table, key, value


def _check_one_line(err, needle):
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err and len(lines) == 1, err
    assert needle in lines[0], (needle, lines[0])


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(wrong_entries())
def test_wrong_values_in_every_scene_key(tmp_path, capsys, entry):
    table, key, value = entry
    scene = tmp_path / "fuzz.toml"
    scene.write_text(_scene_text(table, key, value))
    out = tmp_path / "out.png"
    out.write_bytes(b"old")
    code = main(["render", str(scene), "-o", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, (table, key, value, code, err)
    _check_one_line(err, key)
    assert out.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fuzz.toml", "out.png"]


#: Every option that takes a value, per command, with arguments that make the rest valid.
OPTIONS = {
    "render": (["render", "{scene}", "-o", "{out}.png"], ["--width", "--height", "--method", "--gl", "--quality", "--set",
                                                          "--stats", "-o"]),
    "irradiance": (["irradiance", "{scene}", "--grid", "ground:0,0,1,1,2,2", "-o", "{out}.csv"],
                   ["--grid", "--points", "--map", "--method", "--gl", "--quality", "--set", "--stats", "-o"]),
    "sun": (["sun", "--lat", "35", "--lon", "139", "--time", "2026-01-21T12:00:00+09:00"],
            ["--lat", "--lon", "--time", "--elevation", "--timezone"]),
    "sky": (["sky", "--lat", "35", "--lon", "139", "--time", "2026-01-21T12:00:00+09:00"],
            ["--lat", "--lon", "--time", "--elevation", "--timezone", "--P"]),
    "season": (["season", "{scene}", "--dates", "2026-07-21", "-o", "{out}"], ["--dates", "--width", "--height", "-o"]),
    "study": (["study", "{scene}", "--grid", "ground:0,0,1,1,2,2", "-o", "{out}.csv", "--workers", "0", "--from", "12:00",
               "--to", "12:30", "--step", "30min"],
              ["--grid", "--date", "--from", "--to", "--step", "--contours", "--workers", "--scheduler", "--retries",
               "--cache", "--max-steps", "--maps", "-o"]),
    "info": (["info"], ["--gl"]),
}
GARBAGE = st.sampled_from(["", " ", "nan", "inf", "-inf", "1e999", "-1", "0", "abc", "12:99", "2026-13-01", "9" * 30,
                           "ground:", "x=y", "tcp://", "missing/dir/file", "\u00e9\u00e8", "--", "-0.5"])
OPTION_CASES = [(c, o) for c, (_, opts) in OPTIONS.items() for o in opts]


@pytest.mark.gl  # renders where a value turns out valid
@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(st.sampled_from(OPTION_CASES), GARBAGE)
def test_wrong_values_in_every_option(tmp_path, capsys, monkeypatch, case, value):
    command, option = case
    monkeypatch.chdir(tmp_path)  # relative names (--maps nan) land in the test's folder
    base, _ = OPTIONS[command]
    scene = tmp_path / "ok.toml"
    scene.write_text(_scene_text("render", "N1", 5))
    out = tmp_path / "out"
    args = [a.format(scene=scene, out=out) for a in base]
    if option in args:
        args[args.index(option) + 1] = value
    else:
        args += [option, value]
    existing = {p.name for p in tmp_path.iterdir()}
    code = main(args)
    err = capsys.readouterr().err
    assume(code != 0)  # a value that is valid after all (e.g. --elevation 0; --width -0.5 is not)
    assert code == 2, (args, code, err)
    lines = [line for line in err.splitlines() if line.strip()]
    assert "Traceback" not in err and len(lines) == 1, err
    names = {option, option.lstrip("-"), "argument", "time", "output", "scene", "grid", "points", "elevation", "gl"}
    assert any(n in lines[0] for n in names), lines[0]
    assert {p.name for p in tmp_path.iterdir()} == existing, "a failed run left files"
