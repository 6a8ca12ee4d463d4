"""Steps of a reproduction run and how a finished one is recognised (resumability).

A step writes into its own folder under the run's folder and, only once every output is on disk,
a manifest ``step.json`` beside them: the step's **spec** (everything its result depends on: the
kind, controller, rig, seed, protocol placement, the SHA-256 of the identified ``params.yaml`` it
controls with, the bench settings) and, per output file, its size and SHA-256.

A step is **complete** when its ``step.json`` exists, its spec equals the spec the present run
would give, and every file it lists is there with the listed size and hash. A complete step is
skipped on a re-run; any other step's folder is emptied and the step runs again. So an
interrupted step (no manifest yet), a changed setting (``--quick`` after a default run, another
seed, ``--vision``), a re-identified model, and a truncated or edited output all re-run exactly
the steps they affect.
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
import shutil
from pathlib import Path
from typing import Callable, Mapping

__all__ = ["Step", "MANIFEST", "is_complete", "write_manifest", "read_manifest", "file_digest",
           "clear_step"]

MANIFEST = "step.json"


@dataclasses.dataclass(frozen=True)
class Step:
    """One unit of a run: ``name`` (also its folder below the run's folder), ``spec`` (a JSON-able
    mapping of everything the result depends on), ``action`` (run it: writes into the folder) and
    the files it must leave (``outputs``, relative to its folder; glob patterns allowed)."""

    name: str
    folder: Path
    spec: Mapping
    action: Callable[[], object]
    outputs: tuple[str, ...]
    title: str = ""
    #: empty the folder before running again (False: the step resumes inside its folder)
    clear: bool = True


def file_digest(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _canonical(spec: Mapping) -> str:
    return json.dumps(spec, sort_keys=True, default=str)


def read_manifest(folder: Path) -> dict | None:
    path = Path(folder) / MANIFEST
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def is_complete(step: Step) -> tuple[bool, str]:
    """(complete?, why not) of ``step`` in its folder; see the module docstring."""
    manifest = read_manifest(step.folder)
    if manifest is None:
        return False, "not run yet" if not step.folder.exists() else "no finished manifest"
    if _canonical(manifest.get("spec", {})) != _canonical(json.loads(_canonical(step.spec))):
        return False, "settings changed"
    files = manifest.get("files")
    if not isinstance(files, dict) or not files:
        return False, "manifest lists no files"
    for rel, meta in files.items():
        path = step.folder / rel
        try:
            if path.stat().st_size != meta.get("bytes") or file_digest(path) != meta.get("sha256"):
                return False, f"{rel} changed"
        except OSError:
            return False, f"{rel} missing"
    return True, "complete"


def _outputs(step: Step) -> list[Path]:
    found: list[Path] = []
    for pattern in step.outputs:
        matches = sorted(step.folder.glob(pattern))
        if not matches:
            raise FileNotFoundError(f"step {step.name}: output {pattern} was not written in "
                                    f"{step.folder}")
        found += [m for m in matches if m.is_file()]
    return found


def write_manifest(step: Step, wall_s: float, summary: Mapping | None = None) -> Path:
    """Write ``step.json`` after the step's outputs are on disk (raises if one is missing)."""
    from ... import __version__
    files = {p.relative_to(step.folder).as_posix(): {"bytes": p.stat().st_size,
                                                     "sha256": file_digest(p)}
             for p in _outputs(step)}
    record = {"step": step.name, "spec": json.loads(_canonical(step.spec)), "files": files,
              "wall_s": round(float(wall_s), 3), "summary": dict(summary or {}),
              "finished_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(
                  timespec="seconds"),
              "mammobot_oc": __version__}
    path = step.folder / MANIFEST
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=1) + "\n")
    tmp.replace(path)
    return path


def clear_step(step: Step, run_folder: Path) -> None:
    """Empty the step's folder before it runs again (only a folder inside the run's folder)."""
    folder = step.folder.resolve()
    root = Path(run_folder).resolve()
    if root not in folder.parents:
        raise ValueError(f"step {step.name}: folder {folder} is not inside the run folder {root}")
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
