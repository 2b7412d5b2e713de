"""What ``afmplay batch`` and ``afm build-batch`` share: their options, the Dask connection, the
progress bar, the summary, the report and the exit status."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import click

from afm.batch.runner import DONE, FAILED, INTERRUPTED, SKIPPED, Interrupted, JobResult
from fapstream.atomic import atomic_output

DASK_HINT = 'pip install "afmplay[dask]"'

EPILOG_RUNNING = """\b
Running: local worker processes by default (--workers, default: the CPUs);
each keeps what it has loaded for the jobs that follow. With --scheduler
tcp://HOST:8786 the jobs go to a Dask cluster instead (needs
pip install "afmplay[dask]"; its workers must see the same files, and run
one thread each: dask worker --nthreads 1). A failed job is reported and
the others go on; outputs appear only when complete, so Ctrl-C leaves
nothing half-written, and --resume then skips the jobs already done.
Exit status: 0 when every job is done or skipped, 1 when any failed, 130
when interrupted.
"""


def batch_options(command: Callable) -> Callable:
    """--out-dir, --workers, --scheduler, --resume, --report, --quiet."""
    options = (
        click.option(
            "--out-dir",
            type=click.Path(file_okay=False, path_type=Path),
            default=".",
            show_default=True,
            help="Where the jobs' outputs go (a relative output is taken from here; inputs are "
            "taken from the job file's folder).",
        ),
        click.option(
            "-j",
            "--workers",
            type=click.IntRange(min=1),
            help="Local worker processes [default: the CPUs].",
        ),
        click.option(
            "--scheduler",
            metavar="ADDRESS",
            help="Run on the Dask cluster of this scheduler (tcp://host:8786) instead.",
        ),
        click.option(
            "--resume", is_flag=True, help="Skip jobs whose outputs exist and are complete."
        ),
        click.option(
            "--report",
            type=click.Path(dir_okay=False, path_type=Path),
            help="Write every job's outcome (status, seconds, error) as JSON.",
        ),
        click.option(
            "-q",
            "--quiet",
            is_flag=True,
            help="No progress bar and no summary (failures are said).",
        ),
    )
    for option in reversed(options):
        command = option(command)
    return command


def connect(scheduler: str):
    """A `distributed.Client` of ``scheduler``, or a one-line error saying what is missing."""
    try:
        from distributed import Client
    except ImportError:
        raise click.ClickException(f"--scheduler needs Dask: {DASK_HINT}") from None
    try:
        return Client(scheduler, timeout="10s")
    except (OSError, TimeoutError, ValueError) as error:
        raise click.ClickException(
            f"cannot reach the Dask scheduler at {scheduler}: {error}"
        ) from None


def batch_command(name: str, reader: str, what: str, help: str, epilog: str) -> click.Command:
    """A batch command: read the job file with ``reader`` ("module:function", imported when the
    command runs, so that ``--help`` answers at once), then `run_batch` with ``what`` as the
    progress bar's label."""

    @click.command(name, help=help, epilog=epilog,
                   context_settings={"help_option_names": ["-h", "--help"]})  # fmt: skip
    @click.argument("jobs_file", metavar="JOBS", type=click.Path(dir_okay=False, path_type=Path))
    @batch_options
    def command(jobs_file, out_dir, workers, scheduler, resume, report, quiet) -> None:
        import importlib

        from afm.batch import JobFileError

        module, function = reader.split(":")
        try:
            jobs = getattr(importlib.import_module(module), function)(jobs_file, out_dir)
        except JobFileError as error:
            raise click.ClickException(str(error)) from None
        run_batch(jobs, what=what, workers=workers, scheduler=scheduler, resume=resume,
                  report=report, quiet=quiet)  # fmt: skip

    return command


def run_batch(
    jobs: Sequence,
    *,
    what: str,
    workers: int | None,
    scheduler: str | None,
    resume: bool,
    report: Path | None,
    quiet: bool,
) -> None:
    """Run ``jobs`` (`afm.batch.run_jobs`) under a progress bar, then the summary, the report
    and the exit status."""
    from afm.batch.runner import default_workers, run_jobs
    from fapstream.cli import check_writable

    if workers is not None and scheduler is not None:
        raise click.UsageError("--workers is for local workers: a Dask cluster has its own")
    if report is not None:
        check_writable(report)  # now, not after hours of work
    client = connect(scheduler) if scheduler else None
    where = (
        f"on {scheduler}" if client else f"{min(workers or default_workers(), len(jobs))} workers"
    )
    counts = {DONE: 0, SKIPPED: 0, FAILED: 0}
    started = time.perf_counter()

    latest = [""]  # what a running job last said of its progress

    def show(item: JobResult | str | None) -> str:
        if item is None:
            return ""
        tally = ", ".join(f"{n} {s}" for s, n in counts.items() if n)
        return " | ".join(t for t in (tally, latest[0]) if t)

    interrupted = False
    with click.progressbar(
        length=len(jobs),
        label=f"{what} ({where})",
        show_pos=True,
        show_eta=True,
        item_show_func=show,
        file=sys.stderr,
        hidden=quiet,
    ) as bar:

        def step(result: JobResult) -> None:
            counts[result.status] = counts.get(result.status, 0) + 1
            bar.update(1, result)

        def told(job, text: str) -> None:
            latest[0] = f"{Path(job.outputs[0]).name}: {text}" if job.outputs else text
            bar.current_item = latest[0]  # update(0, ...) would not draw: no step was made
            bar.render_progress()

        try:
            results = run_jobs(jobs, workers=workers, client=client, resume=resume,
                               on_result=step, on_progress=told)  # fmt: skip
        except Interrupted as stop:
            results, interrupted = stop.results, True
        finally:
            if client is not None:
                client.close()
    elapsed = time.perf_counter() - started
    if report is not None:
        _write_report(report, results, elapsed, where, interrupted)
    _summarize(results, elapsed, where, interrupted, tally=not quiet or interrupted)
    if interrupted:
        sys.exit(130)
    if any(r.status == FAILED for r in results):
        sys.exit(1)


def _summarize(
    results: list[JobResult], elapsed: float, where: str, interrupted: bool, tally: bool
) -> None:
    """Every failed job (errors are said even with --quiet), then the counts if ``tally``."""
    for result in results:
        if result.status == FAILED:
            names = ", ".join(str(p) for p in result.job.outputs)
            click.echo(f"failed: line {result.job.line} ({names}): {result.error}", err=True)
    if not tally:
        return
    said = ", ".join(f"{n} {s}" for s, n in _tally(results).items() if n)
    stop = "interrupted after" if interrupted else "in"
    click.echo(f"{len(results)} jobs: {said}; {stop} {elapsed:.1f} s ({where})", err=True)


def _tally(results: list[JobResult]) -> dict[str, int]:
    tally = {DONE: 0, SKIPPED: 0, FAILED: 0, INTERRUPTED: 0}
    for result in results:
        tally[result.status] = tally.get(result.status, 0) + 1
    return tally


def _write_report(
    path: Path, results: list[JobResult], elapsed: float, where: str, interrupted: bool
) -> None:
    summary = {"jobs": len(results), **_tally(results), "seconds": round(elapsed, 3)}
    summary.update(where=where, interrupted=interrupted)
    with atomic_output(path) as handle:
        json.dump({"summary": summary, "jobs": [r.as_dict() for r in results]}, handle, indent=1)
