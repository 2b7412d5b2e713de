"""``afm build-batch``: build every model of a job file, on this machine or a Dask cluster."""

from __future__ import annotations

from pathlib import Path

import click

from afm.batch.command import EPILOG_RUNNING, batch_options, run_batch

EPILOG = (
    """\b
A job file is CSV with a header line, or JSON lines (one object a job).
Columns, one model a row (afm build's options of the same names):
  mesh fdp output   the mesh, its feature points, the .afm to write
  parts             more meshes (eyes, teeth, tongue), separated by spaces
  report            the build report (.json)
  allow_missing low_level_only lattice faps (FAP numbers, spaces between)
\b
Example (heads.csv):
  mesh,fdp,output,report
  anna.obj,anna.fdp,anna.afm,anna-build.json
  ben.obj,ben.fdp,ben.afm,
\b
Each build runs in one worker (the heads are built side by side);
every row is checked first, and bad rows are listed by line.
"""
    + EPILOG_RUNNING
)


@click.command(
    "build-batch", epilog=EPILOG, context_settings={"help_option_names": ["-h", "--help"]}
)
@click.argument("jobs_file", metavar="JOBS", type=click.Path(dir_okay=False, path_type=Path))
@batch_options
def command(jobs_file, out_dir, workers, scheduler, resume, report, quiet) -> None:
    """Build every model of the job file JOBS (CSV or JSON lines) into --out-dir."""
    from afm.batch import JobFileError
    from afm.builder.batch import build, read_build_jobs

    try:
        jobs = read_build_jobs(jobs_file, out_dir)
    except JobFileError as error:
        raise click.ClickException(str(error)) from None
    run_batch(
        jobs,
        build,
        what="building",
        workers=workers,
        scheduler=scheduler,
        resume=resume,
        report=report,
        quiet=quiet,
    )
