"""Write the model files of the second real scene (scenes/site/) with the tests' own writer
(tests/model_files.py, through trimesh's exporters): nothing is downloaded.

    python scripts/write_site.py [FOLDER]     (default: scenes/site)
"""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from model_files import terrain_height, write_site  # noqa: E402

if __name__ == "__main__":
    folder = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "scenes" / "site"
    write_site(folder)
    import numpy as np

    x, y = np.meshgrid(np.linspace(-60, 60, 49), np.linspace(-60, 60, 49))
    print(f"wrote {folder}; the terrain's lowest point is at z = {terrain_height(x, y).min():.4f} m")
