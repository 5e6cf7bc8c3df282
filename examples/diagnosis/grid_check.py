"""Compare the grids on this machine with the grid digests a committed study record holds.

    python examples/diagnosis/grid_check.py RECORD [--grid-dir DIR] [--json PATH]

A run record (``results/<system>/runs/<variant>/seed<k>.json``) keeps, for each grid file its
potential reads, the content hash, solve settings and block statistics
(:func:`ndclf.rl.fingerprint.grid_digest`). After ``ndclf solve`` on another machine this tool
says, per grid: whether the content hash is equal, whether the grids are equal within the
fingerprint's tolerance (:func:`ndclf.rl.fingerprint.grids_close`), the largest difference of a
block statistic relative to the grid's scale, and which solve settings differ. Prints one JSON
object; ``--json`` also writes it, with this machine's provenance. Exit code 1 when a grid is
missing or differs beyond tolerance.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _setting_diffs(a, b, path: str = "") -> list[str]:
    """The leaves where two settings trees differ, as ``"path: a -> b"``."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b), key=str):
            out += _setting_diffs(a.get(key), b.get(key), f"{path}.{key}" if path else str(key))
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b))
                for d in _setting_diffs(x, y, f"{path}[{i}]")]
    both_nan = isinstance(a, float) and isinstance(b, float) and a != a and b != b
    return [] if a == b or both_nan else [f"{path}: {a!r} -> {b!r}"]


def compare(record: dict, grid_dir: Path) -> dict:
    """Per grid of ``record``'s fingerprint: ``{"same_hash", "within_tolerance",
    "max_block_diff_rel", "settings_differ"}`` against the file of that name in ``grid_dir``."""
    from ndclf.rl.fingerprint import grid_digest, grids_close
    fp = record.get("fingerprint") or (record.get("result") or {}).get("fingerprint") or {}
    out = {}
    for key, old in sorted((fp.get("grids") or {}).items()):
        path = grid_dir / key.split("/", 1)[-1]
        new = grid_digest(path)
        row = {"file": str(path), "same_hash": new.get("sha256") == old.get("sha256"),
               "within_tolerance": grids_close(old, new)}
        if "blocks" in old and "blocks" in new:
            ba, bb = old["blocks"], new["blocks"]
            scale = max(abs(ba["scale"]), abs(bb["scale"])) or 1.0
            diffs = [abs(x - y) for k in ("mean", "min", "max")
                     for x, y in zip(ba[k], bb[k]) if x is not None and y is not None]
            row["max_block_diff_rel"] = max(diffs, default=0.0) / scale
            row["settings_differ"] = _setting_diffs(old["settings"], new["settings"])
        else:
            row["missing"] = new.get("sha256") == "missing"
        out[key] = row
    return out


def main(argv=None) -> int:
    """Entry point (module docstring); returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("record", type=Path, help="a study run record (seed<k>.json)")
    parser.add_argument("--grid-dir", type=Path, default=None,
                        help="folder of the grid files (default: the record config's "
                             "output_dir/grids, else outputs/<experiment>/grids)")
    parser.add_argument("--json", type=Path, default=None, help="also write the result here")
    args = parser.parse_args(argv)
    record = json.loads(args.record.read_text())
    cfg = record.get("config") or {}
    grid_dir = args.grid_dir or Path(cfg.get("output_dir") or
                                     Path("outputs") / str(cfg.get("experiment"))) / "grids"
    grids = compare(record, grid_dir)
    if not grids:
        print(f"{args.record}: its fingerprint holds no grid digests", file=sys.stderr)
        return 1
    from ndclf.provenance import provenance
    result = {"kind": "grid_check", "record": str(args.record), "grids": grids,
              "provenance": provenance()}
    text = json.dumps(result, indent=1)
    print(text)
    if args.json:
        from ndclf.files import atomic_write_text
        atomic_write_text(args.json, text + "\n")
    return 0 if all(g.get("within_tolerance") for g in grids.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
