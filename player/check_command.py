"""``afm check``: is every frame a face? The checks of `player.checks` on a model's own targets
and on every frame of the streams given, as the player draws them.

`command` is a click command; the ``afm`` group registers it lazily.
"""

from __future__ import annotations

import json
from pathlib import Path

import click
import numpy as np

from player.checks import FrameChecker, FrameChecks, check_frames, check_targets
from player.cli import load_model, load_stream


@click.command(
    "check",
    context_settings={"help_option_names": ["-h", "--help"]},
    epilog="""\b
Checks, per frame, on the skin, with head rotation set aside:
  fold     no triangle turns more than 90 degrees from its rest normal
  stretch  every edge stays between 0.3 and 2.5 times its rest length
  lips     no upper-lip point (2.2, 2.6, 2.7, 8.1) below its lower partner by > 1% of MW0
  contact  no teeth or tongue triangle crosses the skin, no eyeball comes through the lids
           (crossings already there at rest do not count)
  crease   the 99th percentile of the change of dihedral angle over the skin's edges is at
           most 30 degrees (25 for a single key, viseme or expression at its own value)

\b
Examples:
  afm check face.afm                          # the model's own keys, visemes, expressions
  afm check face.afm speech.fap other/*.fap   # and every frame of these streams
  afm check face.afm speech.fap --json > report.json
""",
)
@click.argument("face", type=click.Path(dir_okay=False, path_type=Path), metavar="FACE.afm")
@click.argument(
    "streams", nargs=-1, type=click.Path(dir_okay=False, path_type=Path), metavar="[STREAM.fap]..."
)
@click.option(
    "--fps", type=click.FloatRange(min=0, min_open=True), help="Check at this frame rate."
)
@click.option(
    "--show",
    type=click.IntRange(min=0),
    default=10,
    show_default=True,
    help="Failing frames to list per stream (0: only the counts).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the whole report as JSON.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar.")
def command(
    face: Path, streams: tuple[Path, ...], fps: float | None, show: int, as_json: bool, quiet: bool
) -> None:
    """Check that every frame FACE.afm plays is a plausible face: its keys, visemes and
    expressions at their own values, and every frame of each STREAM.fap. Exit status 1 if any
    fails."""
    model = load_model(face)
    loaded = [(path, load_stream(path, quiet or as_json)) for path in streams]
    checker = FrameChecker(model)
    names, targets = check_targets(checker.model, checker=checker)
    report = {"model": str(face), "targets": _target_entry(names, targets), "streams": []}
    failed = bool(targets.failing().any())
    if not as_json:
        _say_targets(face, names, targets, show)
    for path, stream in loaded:
        with click.progressbar(
            length=max(len(stream), 1),
            label=f"checking {path.name}",
            file=None if not (quiet or as_json) else _Null(),
        ) as bar:
            figures = check_frames(
                checker.rig, stream, fps=fps, checker=checker, progress=bar.update
            )
        entry = _stream_entry(path, figures)
        report["streams"].append(entry)
        failed |= entry["failing"] > 0
        if not as_json:
            _say_stream(path, figures, show)
    if as_json:
        click.echo(json.dumps(report, indent=1))
    raise SystemExit(1 if failed else 0)


class _Null:
    """A stream that swallows the progress bar."""

    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False


def _target_entry(names: list[str], figures: FrameChecks) -> dict:
    failing = figures.failing()
    return {
        **figures.summary(),
        "crease_median": float(np.median(figures.crease)) if len(figures) else 0.0,
        "failures": [
            {"target": names[i], "reasons": figures.reasons(i)} for i in np.flatnonzero(failing)
        ],
        "crease": {name: round(float(c), 2) for name, c in zip(names, figures.crease, strict=True)},
    }


def _stream_entry(path: Path, figures: FrameChecks) -> dict:
    return {
        "stream": str(path),
        **figures.summary(),
        "failures": [
            {"frame": int(i), "time": float(figures.times[i]), "reasons": figures.reasons(i)}
            for i in np.flatnonzero(figures.failing())
        ],
    }


def _say_targets(face: Path, names: list[str], figures: FrameChecks, show: int) -> None:
    failing = np.flatnonzero(figures.failing())
    worst = int(np.argmax(figures.crease)) if len(figures) else 0
    crease = (
        f"crease p99 median {np.median(figures.crease):.1f}, worst {figures.crease[worst]:.1f} "
        f"deg ({names[worst]})"
        if len(figures)
        else "no targets"
    )
    click.echo(f"{face}: {len(names)} targets, {len(failing)} fail at their own value ({crease})")
    for i in failing[:show] if show else []:
        click.echo(f"   {names[i]}: {'; '.join(figures.reasons(i))}")
    if show and len(failing) > show:
        click.echo(f"   ... and {len(failing) - show} more")


def _say_stream(path: Path, figures: FrameChecks, show: int) -> None:
    summary = figures.summary()
    failing = np.flatnonzero(figures.failing())
    counts = ", ".join(f"{name} {count}" for name, count in summary["by_check"].items())
    line = f"{path}: {summary['frames']} frames, {summary['failing']} fail"
    line += f" ({100 * summary['share']:.1f}%)" if summary["frames"] else ""
    click.echo(line + (f": {counts}" if summary["failing"] else ""))
    for i in failing[:show] if show else []:
        click.echo(f"   frame {i} ({figures.times[i]:.2f} s): {'; '.join(figures.reasons(i))}")
    if show and len(failing) > show:
        click.echo(f"   ... and {len(failing) - show} more")
