"""Time to build the sky table and the box coefficients (Table 1 row "sky luminance
distribution"; the paper: 3.5 s), as a ratio to one numpy evaluation of the sky radiance over
1e5 directions in the same run.

    python benchmarks/sky_table.py [--repeat 5]
"""
import argparse
import time

import numpy as np

from _common import markdown, save
from lumiscape.sky.atmosphere import AtmosphereParameters, OpticalDepthTable, SingleScatteringSky
from lumiscape.box.lighting import build_illumination
from lumiscape.box.parallelepiped import BoxSettings
from lumiscape.sky.sun import solar_position


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    sun = solar_position(35.68, 139.77, "2026-01-21T12:00:00+09:00")
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(100_000, 3))
    dirs[:, 2] = np.abs(dirs[:, 2])
    rows, data = [], {}
    t_depth = min(_time(lambda: OpticalDepthTable(AtmosphereParameters())) for _ in range(args.repeat))
    sky = SingleScatteringSky(sun.direction, sun.distance_au)
    t_eval = min(_time(lambda: sky.radiance(dirs)) for _ in range(args.repeat))
    t_build = min(_time(lambda: build_illumination(sun, {"P": 0.8}, BoxSettings(), 35.68, 139.77, 1))
                  for _ in range(args.repeat))
    data = {"optical_depth_table_s": t_depth, "sky_radiance_1e5_dirs_s": t_eval,
            "sky_table_box_and_correction_s": t_build, "ratio_build_to_1e5_eval": t_build / t_eval,
            "paper_s": 3.5}
    rows = [["optical-depth table (once per atmosphere)", f"{t_depth:.3f}"],
            ["sky radiance, 1e5 directions (numpy)", f"{t_eval:.3f}"],
            ["sky table + box coefficients + seasonal correction (default settings)", f"{t_build:.3f}"],
            ["ratio build / 1e5 evaluation", f"{t_build / t_eval:.3f}"],
            ["paper (SGI Indigo Elan)", "3.5"]]
    table = markdown(["step", "seconds (best of %d)" % args.repeat], rows)
    print(table)
    save("sky_table", table, data)


def _time(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
