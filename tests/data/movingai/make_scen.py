"""Write the scenario file of a Moving AI map that ships without one (``orz900d.map.scen``).

    python tests/data/movingai/make_scen.py tests/data/movingai/orz900d.map [--count 40] [--seed 0]

Start and goal pairs are drawn at random (numpy, fixed ``--seed``) among the map's passable cells that are
connected to each other (4-connected components, which are the components under the no-corner-cutting
8-neighbour rule: a diagonal move needs both of its straight neighbours free), and kept so that the lengths
spread over ten equal bands up to the longest drawn: ``--count`` / 10 a band where the band has them.  The
optimal length of each is computed by python-tcod's A* over a ``CustomGraph`` with the same move rules
(``bench/bench_planner.py``'s exact tcod graph, not this project's planner), so the file checks the planner
against another implementation.  The format is Moving AI's ``version 1`` (bucket = length // 4, as theirs);
needs the bench extra (tcod, scipy).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))

from bench.bench_planner import time_tcod_exact  # noqa: E402
from protocol.mapfile import load_map  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("map", type=Path)
    ap.add_argument("--count", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--draws", type=int, default=200, help="random pairs to choose from")
    args = ap.parse_args(argv)
    from scipy import ndimage

    occ = load_map(args.map)
    labels, _ = ndimage.label(~occ)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    cells = np.argwhere(labels == int(np.argmax(sizes)))
    rng = np.random.default_rng(args.seed)
    drawn = []
    for _ in range(args.draws):
        a, b = cells[rng.choice(len(cells), 2, replace=False)]
        start, goal = tuple(int(v) for v in a), tuple(int(v) for v in b)
        drawn.append((time_tcod_exact(occ, start, goal)[1], start, goal))
    longest = max(d[0] for d in drawn)
    per_band = max(1, args.count // 10)
    chosen = []
    for band in range(10):
        lo, hi = longest * band / 10, longest * (band + 1) / 10
        chosen += [d for d in drawn if lo < d[0] <= hi][:per_band]
    out = args.map.with_name(args.map.name + ".scen")
    w, h = occ.shape
    lines = ["version 1"] + [f"{int(length // 4)}\t{args.map.name}\t{w}\t{h}\t{s[0]}\t{s[1]}\t{g[0]}\t{g[1]}"
                             f"\t{length:.8f}" for length, s, g in sorted(chosen)]
    out.write_text("\n".join(lines) + "\n")
    print(f"{out}: {len(chosen)} scenarios, lengths {chosen and min(c[0] for c in chosen):.1f}-{longest:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
