"""Writes the example maps used by scenarios/*.toml: ``python maps/make_maps.py``.

Arrays are indexed ``occ[x, y(, z)]`` (True = obstacle), cell size 1 m (docs/ICD.md, "Frames and units").
Obstacles are axis-aligned blocks, given below as inclusive cell ranges, with at least three free
cells between blocks and around the start and goal of the scenarios.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

#: demo.npy, 30 x 30: blocks (x0, x1, y0, y1), inclusive.
DEMO_BLOCKS = ((7, 10, 10, 14), (13, 17, 3, 6), (14, 18, 15, 19), (22, 25, 8, 11), (6, 9, 21, 24))
#: demo3d.npy, 20 x 20 x 10: blocks (x0, x1, y0, y1, z0, z1), inclusive; z is depth.
DEMO3D_BLOCKS = ((5, 8, 4, 7, 0, 9), (11, 14, 11, 14, 3, 9), (4, 7, 12, 15, 0, 5), (12, 15, 3, 6, 5, 9))


def demo() -> np.ndarray:
    occ = np.zeros((30, 30), dtype=bool)
    for x0, x1, y0, y1 in DEMO_BLOCKS:
        occ[x0:x1 + 1, y0:y1 + 1] = True
    return occ


def demo3d() -> np.ndarray:
    occ = np.zeros((20, 20, 10), dtype=bool)
    for x0, x1, y0, y1, z0, z1 in DEMO3D_BLOCKS:
        occ[x0:x1 + 1, y0:y1 + 1, z0:z1 + 1] = True
    return occ


def main() -> None:
    for name, occ in (("demo.npy", demo()), ("demo3d.npy", demo3d())):
        np.save(HERE / name, occ)
        print(f"{name}: shape {occ.shape}, {int(occ.sum())} obstacle cells")


if __name__ == "__main__":
    main()
