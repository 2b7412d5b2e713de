"""Many jobs at once (``afmplay batch``, ``afm build-batch``): job files, worker processes on
this machine or a Dask cluster, resumable, with a result for every job.

The kinds of job live with what they do (`player.batch` renders, `afm.builder.batch` builds);
this package holds what they share: reading job files (`read_rows`, `Fields`), running jobs
(`run_jobs`) and telling whether an output is complete (`is_complete`).
"""

from afm.batch.complete import is_complete
from afm.batch.jobfile import Fields, JobFileError, Row, jobs_from_rows, read_rows
from afm.batch.runner import (
    DONE,
    FAILED,
    INTERRUPTED,
    NOT_RUN,
    SKIPPED,
    Control,
    Interrupted,
    JobResult,
    Stopped,
    default_workers,
    run_jobs,
)

__all__ = [
    "DONE",
    "Control",
    "FAILED",
    "INTERRUPTED",
    "NOT_RUN",
    "SKIPPED",
    "Fields",
    "Interrupted",
    "JobFileError",
    "JobResult",
    "Row",
    "Stopped",
    "default_workers",
    "is_complete",
    "jobs_from_rows",
    "read_rows",
    "run_jobs",
]
