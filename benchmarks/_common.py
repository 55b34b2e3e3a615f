"""Shared helpers for the benchmark scripts: results folder, Markdown/JSON writers."""
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"  # ignored by git
sys.path.insert(0, str(ROOT))


def image_parser(width=64, height=48):
    """Arguments every rendering benchmark takes: image size and GL backend."""
    import argparse

    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=width)
    ap.add_argument("--height", type=int, default=height)
    ap.add_argument("--gl", default=None, help="egl or osmesa (default: $LUMISCAPE_GL, else egl)")
    return ap


def save(name, table_md: str, data: dict):
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{name}.md").write_text(table_md + "\n")
    (RESULTS / f"{name}.json").write_text(json.dumps(data, indent=2, default=float) + "\n")
    print(f"[wrote {RESULTS / name}.md and .json]")


def markdown(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)
