"""A run's output directory: the files a run writes, and recognising a previous run's
(so a new run never mixes its snapshots with an old one's, and ``--overwrite``
removes only what this tool wrote, never a user's other files).

A run's files are the names in its ``summary.json`` "files" list (plain names of
this tool's patterns only: a summary is user-editable text) and, for a run that
never wrote its summary (interrupted), the snapshots whose ``Code`` group says
lagrange2c wrote them.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

SUMMARY = "summary.json"
_SNAPSHOT = re.compile(r"snapshot_\d{4,}\.hdf5")
_OURS = re.compile(r"(snapshot_\d{4,}\.hdf5|[A-Za-z0-9_]+\.png|summary\.json)")


def snapshot_name(k):
    return f"snapshot_{k:04d}.hdf5"


def run_files(scene_name, n_outputs):
    """Every name a run of this scene may write (its restarts' snapshots included)."""
    return ([snapshot_name(k) for k in range(n_outputs + 1)]
            + [SUMMARY, f"{scene_name}.png", f"{scene_name}_diagnostics.png"])


def _regular(path):
    return path.is_file() and not path.is_symlink()


def _written_by_us(path):
    import h5py

    try:
        with h5py.File(path, "r") as f:
            code = f["Code"].attrs.get("Code", b"")
    except (OSError, KeyError):
        return False
    return (code.decode("utf-8", "replace") if isinstance(code, bytes) else str(code)) == "lagrange2c"


def _summary_of_a_run(path):
    """The summary dict if ``path`` is a run's summary.json (a JSON object naming its
    scene and particle count), else None: a user's own summary.json is not ours."""
    if not _regular(path):
        return None
    try:
        with open(path, "rb") as fh:
            doc = json.loads(fh.read(50_000_000))
    except (ValueError, OSError):
        return None
    return doc if isinstance(doc, dict) and {"scene", "n"} <= set(doc) else None


def previous_run(out):
    """The files of a previous run in ``out`` (sorted names; [] if none or no directory)."""
    out = Path(out)
    if not out.is_dir():
        return []
    found = set()
    summary = _summary_of_a_run(out / SUMMARY)
    if summary is not None:
        found.add(SUMMARY)
        listed = summary.get("files", [])
        if isinstance(listed, list):
            found.update(name for name in listed if isinstance(name, str)
                         and _OURS.fullmatch(name) and _regular(out / name))
    for path in out.iterdir():
        if path.name not in found and _SNAPSHOT.fullmatch(path.name) and _regular(path) \
                and _written_by_us(path):
            found.add(path.name)
    return sorted(found)


def foreign(out, names, ours):
    """Those of ``names`` present in ``out`` that are not a previous run's (``ours``):
    a run would replace a user's file there."""
    out = Path(out)
    return [n for n in names if n not in ours and (out / n).exists()]


def describe(names):
    snaps = [n for n in names if _SNAPSHOT.fullmatch(n)]
    rest = [n for n in names if n not in snaps]
    parts = rest + ([f"{len(snaps)} snapshot(s)"] if snaps else [])
    return ", ".join(parts)


def clear(out, names):
    """Remove the previous run's files ``names`` from ``out`` (nothing else)."""
    for name in names:
        (Path(out) / name).unlink(missing_ok=True)
