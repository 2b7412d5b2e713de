"""``afm build``: an Animatable Face Model from a mesh and its feature points, by simulation."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import click

from fapstream.atomic import atomic_output
from fapstream.tables import FIRST_LOW_LEVEL_FAP, MAX_EXPRESSION, MAX_VISEME, NUM_FAPS

# Progress steps of the high-level targets: one a viseme (1..14) and one an expression (1..6);
# select 0 of each is the neutral face, which needs no target.
HIGH_LEVEL_STEPS = MAX_VISEME + MAX_EXPRESSION
# Seconds: a log's time left reads in seconds below this, in minutes above (a build takes minutes).
ETA_IN_SECONDS_BELOW = 90


@click.command("build")
@click.argument("mesh", type=click.Path(dir_okay=False))
@click.argument("fdp_file", metavar="FDPFILE", type=click.Path(dir_okay=False))
@click.option(
    "-o", "--output", required=True, type=click.Path(dir_okay=False), help="The .afm to write."
)
@click.option(
    "--part",
    "parts",
    multiple=True,
    type=click.Path(dir_okay=False),
    help="Another mesh file with parts of the head (eyes, teeth, tongue); repeatable.",
)
@click.option("--report", type=click.Path(dir_okay=False), help="Write the build report as JSON.")
@click.option(
    "--allow-missing",
    is_flag=True,
    help="Leave out the muscles (and their FAPs) whose feature points are missing, and report them.",
)
@click.option(
    "--fap",
    "faps",
    multiple=True,
    type=click.IntRange(FIRST_LOW_LEVEL_FAP, NUM_FAPS),
    help="Build only these low-level FAPs (repeatable); all by default.",
)
@click.option(
    "--low-level-only", is_flag=True, help="Leave out visemes and expressions (a quicker build)."
)
@click.option(
    "-j",
    "--jobs",
    type=click.IntRange(min=1),
    help="Worker processes building targets side by side (default: the CPUs, up to 4; each "
    "holds its own copy of the model). The result is the same for any number.",
)
@click.option(
    "--lattice",
    type=click.IntRange(min=0),
    metavar="N",
    help="Simulate on a simplified copy of the skin of about N vertices and carry the targets "
    "to the full skin [default: 18 per MW0^2 of skin, 1200 for the sample head; a skin at most "
    "1.25 times that is simulated as it is]; 0: simulate the skin itself.",
)
@click.option("--quiet", is_flag=True, help="No progress bar.")
def command(
    mesh, fdp_file, output, parts, report, allow_missing, faps, low_level_only, jobs, lattice, quiet
) -> None:
    """Build an Animatable Face Model from MESH and its MPEG-4 feature points FDPFILE.

    The skin (the surface holding FDP 2.1) becomes a multi-layer tissue with muscles placed from
    the feature points, a skull and a movable jaw; every morph target (keys up each low-level
    FAP's range, one per viseme and expression) is the equilibrium of that anatomy, simulated on
    a lattice (a simplified copy of the skin, see --lattice) and carried to the full skin. Eyes,
    lower teeth and tongue, in MESH or given with --part, become rigid parts.

    Example: afm build samples/head.obj samples/head.fdp -o face.afm --report build.json
    """
    import afm
    from afm.builder.inputs import load_inputs
    from afm.builder.mapping import FAP_ACTIONS
    from afm.builder.synthesis import synthesize
    from afm.builder.workers import default_jobs
    from afm.cli import user_errors

    if not output.lower().endswith(".afm"):
        raise click.BadParameter("the model is written as .afm", param_hint="-o")
    with user_errors():
        inputs = load_inputs(mesh, fdp_file, tuple(parts))
    for note in inputs.notes:
        click.echo(f"note: {note}", err=True)
    high_level = 0 if low_level_only else HIGH_LEVEL_STEPS
    # one step a FAP (all its keys, both ways), one a viseme or expression
    total = sum(1 for n in FAP_ACTIONS if not faps or n in faps) + high_level
    jobs = jobs or default_jobs()
    with _progress(total, quiet) as progress, user_errors():
        model, build = synthesize(
            inputs,
            allow_missing=allow_missing,
            faps=list(faps) or None,
            high_level=not low_level_only,
            progress=progress,
            jobs=jobs,
            lattice=lattice,
        )
    afm.save(model, output)
    if report:
        with atomic_output(report) as handle:
            json.dump(build.as_dict(), handle, indent=1)
    built = sum(k.supported for k in build.keys)
    click.echo(
        f"wrote {output}: {len(model.fap_targets)} FAPs ({built} keys), {len(model.visemes)} visemes, "
        f"{len(model.expressions)} expressions, {len(model.rigid)} rigid channels; "
        f"{len(model.unsupported)} FAPs unsupported; TB {build.tb:.2f} s, TAFM {build.tafm:.1f} s "
        f"({jobs} worker{'s' if jobs > 1 else ''})"
    )
    for note in build.notes:
        if note not in inputs.notes:
            click.echo(f"note: {note}")


@contextmanager
def _progress(total: int, quiet: bool) -> Iterator[Callable[[str], None]]:
    """A bar on a terminal; one line per target with the elapsed time in a log (no terminal)."""
    if quiet:
        yield lambda label: None
    elif sys.stderr.isatty():
        with click.progressbar(
            length=total,
            label="building",
            show_pos=True,
            item_show_func=lambda x: x,
            file=sys.stderr,
        ) as bar:
            yield lambda label: bar.update(1, label)
    else:
        start, done = time.perf_counter(), 0

        def line(label: str) -> None:
            nonlocal done
            done += 1
            elapsed = time.perf_counter() - start
            left = elapsed / (done - 1) * (total - done + 1) if done > 1 else None
            eta = ""
            if left is not None:
                if left < ETA_IN_SECONDS_BELOW:
                    eta = f", {left:.0f} s left"
                else:
                    eta = f", {left / 60:.0f} min left"
            click.echo(f"[{done}/{total} {elapsed:7.1f} s{eta}] {label}", err=True)

        yield line
