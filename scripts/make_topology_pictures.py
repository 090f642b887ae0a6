"""Render the topology examples' stills (vase, sphere to torus, cut in two) into docs/images.

    .venv/bin/python scripts/make_topology_pictures.py [--out docs/images] [--engine CYCLES|WORKBENCH]

In the add-on's shared look; Cycles (the look's lights and soft ground shadow) by default.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "examples"))
sys.path.insert(0, str(REPO))

import _common  # noqa: E402,F401  (Blender user folder, sys.path)
import cut_in_two  # noqa: E402
import sphere_to_torus  # noqa: E402
import vase  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "images")
    ap.add_argument("--engine", choices=("CYCLES", "WORKBENCH"), default="CYCLES")
    ap.add_argument("--samples", type=int, default=32, help="Cycles samples")
    args = ap.parse_args()
    _common.RENDER.update(engine=args.engine, samples=args.samples)
    args.out.mkdir(parents=True, exist_ok=True)
    r = vase.main(args.out / "vase.png", 960, 540)
    print("vase:", {k: v for k, v in r.items() if k != "image"})
    r = sphere_to_torus.main(args.out / "sphere_to_torus.png", 960, 480)
    print("sphere_to_torus:", {k: v for k, v in r.items() if k != "image"})
    r = cut_in_two.main(args.out / "cut_in_two.png", 960, 400)
    print("cut_in_two:", {k: v for k, v in r.items() if k != "image"})


if __name__ == "__main__":
    main()
