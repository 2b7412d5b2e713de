"""``afmplay batch``: render every clip of a job file, on this machine or a Dask cluster."""

from __future__ import annotations

from afm.batch.command import EPILOG_RUNNING, batch_command

EPILOG = (
    """\b
A job file is CSV with a header line, or JSON lines (one object a job).
Columns, one clip a row (all but face optional; afmplay's defaults):
  face (or model)   the .afm to play
  stream | text     a .fap file, or a text to say (voice, rate,
                    liveliness, seed as for --say)
  output            .mp4 or .gif; frames_dir: a folder of PNGs (either
                    or both)
  audio             sound muxed into the MP4
  size camera background anti_aliasing fps start end quality preset
\b
Example (jobs.csv):
  face,stream,audio,output,size
  face.afm,speech.fap,speech.wav,speech.mp4,320x240
  face.afm,joy.fap,,joy.gif,320x240
\b
Every row is checked first: bad rows are listed by line and nothing runs.
"""
    + EPILOG_RUNNING
)


command = batch_command(
    "batch",
    "player.batch:read_jobs",
    what="rendering",
    help="Render every clip of the job file JOBS (CSV or JSON lines) into --out-dir.",
    epilog=EPILOG,
)
