"""``afm build-batch``: build every model of a job file, on this machine or a Dask cluster."""

from __future__ import annotations

from afm.batch.command import EPILOG_RUNNING, batch_command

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


command = batch_command(
    "build-batch",
    "afm.builder.batch:read_build_jobs",
    what="building",
    help="Build every model of the job file JOBS (CSV or JSON lines) into --out-dir.",
    epilog=EPILOG,
)
