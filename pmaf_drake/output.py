"""A run's output folder: checked before the run, holding that run's files only.

The rules (docs/running.md, "What a run writes"):
- the folder is checked with the rest of the input, before anything is built or written: a refused
  run creates nothing and changes nothing;
- a run owns the files of its folder: before it starts it removes every file the previous run
  into that folder wrote (the manifest ``.pmaf_run.json`` lists them), so that nothing of an older
  run is left beside the new files; files that no run wrote are left alone;
- a folder that holds files but no manifest is accepted only when every file in it is one a run
  writes (``metrics.json``, ``replay.html``, ``*.png``: an output folder of an older version),
  and refused otherwise, so that a mistyped ``--output`` cannot delete a user's pictures;
- at the end (also after an internal error, whose ``metrics.json`` says so) the manifest lists
  what this run wrote.
"""
from __future__ import annotations

import fnmatch
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from pmaf_drake.errors import ScenarioError

MANIFEST = ".pmaf_run.json"
# What a run writes into its folder (also what an older version's output folder holds).
RUN_FILE_PATTERNS = ("metrics.json", "replay.html", "*.png")


def _cut(text, n: int = 120) -> str:
    text = str(text)
    return text if len(text) <= n else text[: n - 3] + "..."


@dataclass
class OutputFolder:
    """A checked output folder: ``previous`` the files an earlier run left there (removed by
    :meth:`claim`), ``foreign`` the names no run wrote (left alone)."""

    path: Path
    previous: list = field(default_factory=list)
    foreign: set = field(default_factory=set)

    def claim(self) -> None:
        """Creates the folder and removes the previous run's files (and its manifest)."""
        self.path.mkdir(parents=True, exist_ok=True)
        for name in self.previous + [MANIFEST]:
            f = self.path / name
            if f.is_file() or f.is_symlink():
                f.unlink()

    def written(self) -> list:
        """Names of the files this run wrote (everything in the folder that is not foreign)."""
        if not self.path.is_dir():
            return []
        return sorted(p.name for p in self.path.iterdir()
                      if p.name != MANIFEST and p.name not in self.foreign and p.is_file())

    def finish(self) -> list:
        """Writes the manifest of this run's files; returns their names."""
        names = self.written()
        (self.path / MANIFEST).write_text(json.dumps({"files": names}, indent=1) + "\n")
        return names


def _run_file(name: str) -> bool:
    return any(fnmatch.fnmatch(name, pattern) for pattern in RUN_FILE_PATTERNS)


def check_output_folder(path: str | Path, arg: str = "--output") -> OutputFolder:
    """Checks ``path`` as a run's output folder without changing anything; raises
    :class:`ScenarioError` naming ``arg`` when it cannot be one (a file, under a file, not
    writable, or holding files no run wrote)."""
    p = Path(path)
    shown = _cut(p)
    if p.exists() and not p.is_dir():
        raise ScenarioError(arg, f"'{shown}' is a file, not a folder")
    ancestor = p
    while not ancestor.exists():
        if ancestor.parent == ancestor:
            break
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ScenarioError(arg, f"'{shown}' lies under '{_cut(ancestor)}', which is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ScenarioError(arg, f"'{_cut(ancestor)}' is not writable")
    if not p.exists():
        return OutputFolder(p)
    entries = {e.name for e in p.iterdir()}
    manifest = p / MANIFEST
    if manifest.is_file():
        try:
            listed = json.loads(manifest.read_text()).get("files", [])
        except (OSError, ValueError, AttributeError):
            listed = []
        previous = [n for n in listed if isinstance(n, str) and "/" not in n and n in entries]
        return OutputFolder(p, previous, entries - set(previous) - {MANIFEST})
    foreign = sorted(n for n in entries if not _run_file(n) or not (p / n).is_file())
    if foreign:
        raise ScenarioError(arg, f"'{shown}' holds {len(foreign)} file(s) no run wrote (e.g. "
                                 f"'{_cut(foreign[0], 40)}'); give an empty or new folder")
    return OutputFolder(p, sorted(entries))


def check_new_file(path: str | Path, arg: str) -> Path:
    """Checks that a file can be written at ``path`` (its folder exists, it is not a folder)
    without writing it; raises :class:`ScenarioError` naming ``arg``."""
    p = Path(path)
    if p.is_dir():
        raise ScenarioError(arg, f"'{_cut(p)}' is a folder, not a file")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        what = "is a file" if parent.exists() else "does not exist"
        raise ScenarioError(arg, f"the folder '{_cut(parent)}' {what}")
    if not os.access(parent, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise ScenarioError(arg, f"'{_cut(p)}' is not writable")
    return p
