"""Building many models at once: `BuildJob`, `read_build_jobs` (a job file) and `build`.

Each job is one ``afm build`` run, with one worker process a build: the batch builds heads side
by side instead of one head's targets side by side, so its speed-up is the same and a build
never forks inside a Dask worker (whose processes may not have children).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from afm.batch import Control, Fields, jobs_from_rows, read_rows, run_jobs
from afm.batch.jobfile import require_file
from fapstream.atomic import atomic_output


@dataclass(frozen=True)
class BuildJob:
    """One model: ``mesh`` and its feature points ``fdp`` built into ``output`` (.afm); the
    other fields are ``afm build``'s options of the same names (``faps``: the low-level FAPs to
    build, all when empty)."""

    mesh: Path
    fdp: Path
    output: Path
    parts: tuple[Path, ...] = ()
    report: Path | None = None
    allow_missing: bool = False
    faps: tuple[int, ...] = ()
    low_level_only: bool = False
    lattice: int | None = None
    line: int = field(default=0, compare=False)

    def __post_init__(self) -> None:
        for name in ("mesh", "fdp", "output", "report"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, Path(value))
        object.__setattr__(self, "parts", tuple(Path(p) for p in self.parts))
        if self.output.suffix.lower() != ".afm":
            raise ValueError(f"output: {self.output}: a model is written as .afm")
        if self.report is not None and self.report.suffix.lower() != ".json":
            raise ValueError(f"report: {self.report}: the build report is written as .json")
        bad = [n for n in self.faps if not 3 <= n <= 68]
        if bad:
            raise ValueError(f"faps: low-level FAPs are 3..68, got {', '.join(map(str, bad))}")
        if self.lattice is not None and self.lattice < 0:
            raise ValueError(f"lattice: a vertex count >= 0, got {self.lattice}")

    @property
    def outputs(self) -> tuple[Path, ...]:
        return (self.output,) if self.report is None else (self.output, self.report)

    @property
    def affinity(self) -> None:
        return None  # nothing a build leaves behind helps the next

    def run(self, control: Control) -> dict:
        """Build the model (in this process, one target after another); returns its figures."""
        import afm
        from afm.builder.inputs import load_inputs
        from afm.builder.synthesis import synthesize

        inputs = load_inputs(self.mesh, self.fdp, self.parts)
        model, build = synthesize(
            inputs,
            allow_missing=self.allow_missing,
            faps=list(self.faps) or None,
            high_level=not self.low_level_only,
            progress=lambda label: _target_done(control, label),
            jobs=1,
            lattice=self.lattice,
        )
        control()
        if self.report is not None:
            with atomic_output(self.report) as handle:
                json.dump(build.as_dict(), handle, indent=1)
        afm.save(model, self.output)
        return {
            "faps": len(model.fap_targets),
            "keys": sum(k.supported for k in build.keys),
            "unsupported": len(model.unsupported),
            "tafm_seconds": round(build.tafm, 2),
            "notes": [*inputs.notes, *(n for n in build.notes if n not in inputs.notes)],
        }


def _target_done(control: Control, label: str) -> None:
    control()
    control.tell(label)


#: Columns of a build job file: BuildJob's fields.
COLUMNS = ("mesh", "fdp", "output", "parts", "report", "allow_missing", "faps",
           "low_level_only", "lattice")  # fmt: skip


def read_build_jobs(
    path: str | os.PathLike, out_dir: str | os.PathLike = ".", check_files: bool = True
) -> list[BuildJob]:
    """The jobs of a CSV or JSON-lines job file (columns: `COLUMNS`; ``parts`` and ``faps`` are
    lists, in CSV separated by spaces or ``;``). Inputs are relative to the job file's folder,
    outputs to ``out_dir``. Raises `afm.batch.JobFileError` listing every bad row."""
    path = Path(path)
    inputs, outputs = path.parent, Path(out_dir)

    def make(row) -> BuildJob:
        values = Fields(row, COLUMNS)
        values.check_columns()
        for name in ("mesh", "fdp", "output"):
            if values.get(name) is None:
                raise ValueError(f"no {name}: the column {name} is needed")
        job = BuildJob(
            mesh=values.path("mesh", inputs),
            fdp=values.path("fdp", inputs),
            output=values.path("output", outputs),
            parts=tuple(Path(os.path.normpath(inputs / p)) for p in _part_paths(values)),
            report=values.path("report", outputs),
            allow_missing=values.flag("allow_missing"),
            faps=tuple(_fap_numbers(values)),
            low_level_only=values.flag("low_level_only"),
            lattice=values.integer("lattice", None, low=0),
            line=row.line,
        )
        if check_files:
            for name, file in (
                ("mesh", job.mesh),
                ("fdp", job.fdp),
                *(("parts", p) for p in job.parts),
            ):
                require_file(name, file)
        return job

    return jobs_from_rows(path, read_rows(path), make)


def _items(values: Fields, name: str) -> list[Any]:
    value = values.get(name)
    if value is None:
        return []
    if isinstance(value, list):
        return value
    if isinstance(value, str):
        return [v for v in value.replace(";", " ").split() if v]
    return [value]


def _part_paths(values: Fields) -> list[str]:
    paths = _items(values, "parts")
    for item in paths:
        if not isinstance(item, str) or not item:
            raise ValueError(f"parts: {item!r} is not a file's path")
    return paths


def _fap_numbers(values: Fields) -> list[int]:
    numbers = []
    for item in _items(values, "faps"):
        try:
            if isinstance(item, bool) or (isinstance(item, float) and not item.is_integer()):
                raise ValueError
            numbers.append(int(item))
        except (TypeError, ValueError):
            raise ValueError(f"faps: {item!r} is not a FAP number") from None
    return numbers


#: Build jobs, one a worker (default: the CPUs), or on the Dask cluster of ``client``:
#: `afm.batch.run_jobs`, since each job builds itself.
build = run_jobs
