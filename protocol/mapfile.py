"""Map file loaders (docs/ICD.md, "Map files"): ``.npy``, Moving AI ``.map`` (2D), ``.3dmap`` (3D voxels).

``load_map(path)`` returns a bool occupancy array indexed ``occ[x, y]`` / ``occ[x, y, z]``, True = obstacle.
Every malformed file raises :class:`MapFileError` (a ``ValueError``) with a one-line message naming the file
and what is wrong.  ``load_scenarios(path)`` parses a Moving AI ``.scen`` file.

Formats:

* ``.npy``: a 2D or 3D bool or integer array (nonzero = obstacle), non-empty.
* ``.map``: header lines ``type octile``, ``height H``, ``width W``, ``map``, then H rows of W characters;
  ``.`` and ``G`` are passable, everything else is blocked.  x is the column, y the row, so ``occ[x, y]`` is
  row y, column x (shape (W, H)).
* ``.3dmap``: first line ``voxel X Y Z``, then one ``x y z`` blocked voxel per line (0-based, inside the
  bounds).

This module imports only numpy and the standard library.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

PASSABLE = frozenset(".G")


class MapFileError(ValueError):
    """A map or scenario file is missing, unreadable or malformed."""


@dataclass(frozen=True, slots=True, kw_only=True)
class MovingAIScenario:
    """One line of a Moving AI ``.scen`` file; start/goal are (x = column, y = row)."""

    bucket: int
    map_name: str
    width: int
    height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal_length: float


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MapFileError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise MapFileError(f"{path}: is a directory, not a map file") from None
    except UnicodeDecodeError:
        raise MapFileError(f"{path}: not a text file (invalid UTF-8)") from None
    except OSError as exc:
        raise MapFileError(f"{path}: cannot be read ({exc.strerror or exc})") from None


def _int(path: Path, lineno: int, text: str, what: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise MapFileError(f"{path}:{lineno}: {what} {text!r} is not an integer") from None


def load_npy(path: Path) -> np.ndarray:
    if not path.is_file():
        raise MapFileError(f"{path}: file not found")
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as exc:
        msg = str(exc).splitlines()[0] if str(exc) else "invalid"
        raise MapFileError(f"{path}: not a valid .npy array ({msg})") from None
    except (OSError, EOFError) as exc:
        raise MapFileError(f"{path}: cannot be read as .npy ({exc})") from None
    if not isinstance(arr, np.ndarray):
        raise MapFileError(f"{path}: holds an archive, not a single array")
    if arr.dtype == object or not (arr.dtype == bool or np.issubdtype(arr.dtype, np.integer)):
        raise MapFileError(f"{path}: array dtype {arr.dtype} is not bool or integer")
    if arr.ndim not in (2, 3):
        raise MapFileError(f"{path}: array has {arr.ndim} dimensions, expected 2 or 3")
    if arr.size == 0:
        raise MapFileError(f"{path}: array of shape {arr.shape} is empty")
    return np.ascontiguousarray(arr != 0)


def load_movingai_map(path: Path) -> np.ndarray:
    lines = _read_text(path).splitlines()
    if len(lines) < 4:
        raise MapFileError(f"{path}: too short for a Moving AI map (header type/height/width/map)")
    header = [ln.split() for ln in lines[:4]]
    if header[0] != ["type", "octile"]:
        raise MapFileError(f"{path}:1: expected 'type octile', got {lines[0].strip()!r}")
    dims: dict[str, int] = {}
    for lineno, words in ((2, header[1]), (3, header[2])):
        if len(words) != 2 or words[0] not in ("height", "width"):
            raise MapFileError(
                f"{path}:{lineno}: expected 'height H' or 'width W', got {lines[lineno - 1]!r}"
            )
        dims[words[0]] = _int(path, lineno, words[1], words[0])
    if set(dims) != {"height", "width"}:
        raise MapFileError(f"{path}: header needs both 'height' and 'width'")
    if header[3] != ["map"]:
        raise MapFileError(f"{path}:4: expected 'map', got {lines[3].strip()!r}")
    h, w = dims["height"], dims["width"]
    if h <= 0 or w <= 0:
        raise MapFileError(f"{path}: height {h} and width {w} must be positive")
    rows = [ln.rstrip("\r") for ln in lines[4:]]
    while rows and not rows[-1].strip():
        rows.pop()
    if len(rows) != h:
        raise MapFileError(f"{path}: header says height {h} but the map has {len(rows)} rows")
    occ = np.empty((w, h), dtype=bool)
    for y, row in enumerate(rows):
        if len(row) != w:
            raise MapFileError(f"{path}:{y + 5}: row {y} has {len(row)} characters, expected width {w}")
        occ[:, y] = [ch not in PASSABLE for ch in row]
    return occ


def load_movingai_3dmap(path: Path) -> np.ndarray:
    lines = [ln for ln in _read_text(path).splitlines()]
    if not lines or not lines[0].strip():
        raise MapFileError(f"{path}: empty file; expected a first line 'voxel X Y Z'")
    words = lines[0].split()
    if len(words) != 4 or words[0] != "voxel":
        raise MapFileError(f"{path}:1: expected 'voxel X Y Z', got {lines[0].strip()!r}")
    shape = tuple(_int(path, 1, v, "size") for v in words[1:])
    if any(s <= 0 for s in shape):
        raise MapFileError(f"{path}:1: sizes {shape} must be positive")
    occ = np.zeros(shape, dtype=bool)
    for lineno, line in enumerate(lines[1:], start=2):
        vals = line.split()
        if not vals:
            continue
        if len(vals) != 3:
            raise MapFileError(f"{path}:{lineno}: expected 'x y z', got {line.strip()!r}")
        cell = tuple(_int(path, lineno, v, "coordinate") for v in vals)
        if not all(0 <= c < s for c, s in zip(cell, shape, strict=False)):
            raise MapFileError(f"{path}:{lineno}: voxel {cell} is outside the bounds {shape}")
        occ[cell] = True
    return occ


def load_map(path: str | Path) -> np.ndarray:
    """Load an occupancy grid (True = obstacle) from ``.npy``, ``.map`` or ``.3dmap``."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".npy":
        return load_npy(p)
    if suffix == ".map":
        return load_movingai_map(p)
    if suffix == ".3dmap":
        return load_movingai_3dmap(p)
    raise MapFileError(f"{p}: unknown map format {suffix or '(no extension)'!r}; use .npy, .map or .3dmap")


def load_scenarios(path: str | Path) -> list[MovingAIScenario]:
    """Parse a Moving AI ``.scen`` file (``version 1``, then tab-separated scenario lines)."""
    p = Path(path)
    lines = _read_text(p).splitlines()
    if not lines or lines[0].split() not in (["version", "1"], ["version", "1.0"]):
        raise MapFileError(f"{p}:1: expected 'version 1'")
    out = []
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        f = line.split("\t") if "\t" in line else line.split()
        if len(f) != 9:
            raise MapFileError(f"{p}:{lineno}: expected 9 fields, got {len(f)}")
        ints = [_int(p, lineno, v, "field") for v in (f[0], f[2], f[3], f[4], f[5], f[6], f[7])]
        try:
            opt = float(f[8])
        except ValueError:
            raise MapFileError(f"{p}:{lineno}: optimal length {f[8]!r} is not a number") from None
        out.append(
            MovingAIScenario(
                bucket=ints[0],
                map_name=f[1],
                width=ints[1],
                height=ints[2],
                start=(ints[3], ints[4]),
                goal=(ints[5], ints[6]),
                optimal_length=opt,
            )
        )
    return out
