"""Compare two run directories file by file, leaving out what measures wall-clock time.

``differences(a, b)`` is empty when the runs are the same: the same files, and in each the same
values, except the wall-clock ones (``WALL_CLOCK``): ``result.json``'s ``wall_seconds``,
``updates.csv``'s ``fps``, ``monitor.csv``'s ``t`` column and its ``t_start`` header, and in
``model.zip``'s ``data`` entry SB3's ``start_time`` and each stored episode's ``t``. ``model.zip`` is
compared entry by entry (the archive's own timestamps are left out, and so are the memory addresses
in the reprs of SB3's ``data`` entry, ``<function ... at 0x7f...>``, which differ between any two
processes), ``evaluations.npz`` array by array.
"""

from __future__ import annotations

import base64
import gzip
import io
import json
import pickle
import re
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd

MEMORY_ADDRESS = re.compile(rb" at 0x[0-9a-f]+")
WALL_CLOCK = {"result.json": ("wall_seconds",), "updates.csv": ("fps",), "monitor.csv": ("t",)}


def _text(path: Path) -> str:
    return gzip.decompress(path.read_bytes()).decode() if path.suffix == ".gz" else path.read_text()


def _csv(path: Path, name: str) -> pd.DataFrame:
    text = _text(path)
    if name.startswith("monitor.csv"):  # the first line is a JSON header with the wall-clock start
        text = text.split("\n", 1)[1]
    frame = pd.read_csv(io.StringIO(text))
    return frame.drop(columns=[c for c in WALL_CLOCK.get(name.removesuffix(".gz"), ()) if c in frame])


def _sb3_data(raw: bytes) -> dict:
    """SB3's ``data`` entry of ``model.zip`` without its wall-clock values and memory addresses."""
    data = json.loads(MEMORY_ADDRESS.sub(b"", raw))
    data.pop("start_time", None)
    episodes = data.get("ep_info_buffer")
    if isinstance(episodes, dict) and ":serialized:" in episodes:  # a pickled deque of {r, l, t}
        stored = pickle.loads(base64.b64decode(episodes[":serialized:"]))
        data["ep_info_buffer"] = [{k: v for k, v in episode.items() if k != "t"} for episode in stored]
    return data


def _zip_entries_equal(entry: str, left: bytes, right: bytes) -> bool:
    if entry == "data":
        return _sb3_data(left) == _sb3_data(right)
    return left == right


def _file_difference(a: Path, b: Path) -> str | None:
    name = a.name
    if name.endswith((".csv", ".csv.gz")):
        left, right = _csv(a, name), _csv(b, name)
        if list(left.columns) != list(right.columns) or left.shape != right.shape:
            return f"shape or columns differ ({left.shape} {list(left.columns)} / {right.shape})"
        unequal = [c for c in left.columns if not left[c].equals(right[c])]
        return f"columns {unequal} differ" if unequal else None
    if name == "result.json":
        left, right = (json.loads(_text(p)) for p in (a, b))
        for key in WALL_CLOCK["result.json"]:
            left.pop(key, None), right.pop(key, None)
        return None if left == right else f"{left} != {right}"
    if name == "model.zip":
        with zipfile.ZipFile(a) as za, zipfile.ZipFile(b) as zb:
            if za.namelist() != zb.namelist():
                return f"entries {za.namelist()} != {zb.namelist()}"
            unequal = [e for e in za.namelist() if not _zip_entries_equal(e, za.read(e), zb.read(e))]
        return f"entries {unequal} differ" if unequal else None
    if name.endswith(".npz"):
        with np.load(a) as left, np.load(b) as right:
            if sorted(left.files) != sorted(right.files):
                return f"arrays {left.files} != {right.files}"
            unequal = [k for k in left.files if not np.array_equal(left[k], right[k])]
        return f"arrays {unequal} differ" if unequal else None
    return None if a.read_bytes() == b.read_bytes() else "bytes differ"


def differences(a: Path, b: Path) -> list[str]:
    """What differs between run directories ``a`` and ``b`` (wall-clock values left out); [] when nothing."""
    names_a = sorted(p.relative_to(a).as_posix() for p in Path(a).rglob("*") if p.is_file())
    names_b = sorted(p.relative_to(b).as_posix() for p in Path(b).rglob("*") if p.is_file())
    if names_a != names_b:
        return [f"files differ: {sorted(set(names_a) ^ set(names_b))}"]
    found = (_file_difference(Path(a) / name, Path(b) / name) for name in names_a)
    return [f"{name}: {d}" for name, d in zip(names_a, found, strict=True) if d is not None]
