"""The fuzz target for job files (see `fuzz.py`): hostile variants of CSV and JSON-lines job files
of both kinds, read as `afmplay batch` and `afm build-batch` read them.

A case conforms when each reader returns its jobs or raises `afm.batch.JobFileError` (every bad
row named by line). Half the cases are byte mutations of the seeds (those of the .fap target:
flips, cuts, swapped and repeated lines, huge numbers, re-encodings...); the other half are rows
of random columns holding values of every JSON type (numbers where text is expected, lists,
objects, NUL bytes, names too long for the file system).
"""

from __future__ import annotations

import json
import random
import tempfile
from pathlib import Path

import fuzz_core
import fuzz_fap

from afm.batch import JobFileError
from afm.builder.batch import COLUMNS as BUILD_COLUMNS
from afm.builder.batch import read_build_jobs
from player.batch import COLUMNS as RENDER_COLUMNS
from player.batch import read_jobs

SAMPLES = Path(__file__).resolve().parents[1] / "samples"
FACE, STREAM, MESH, FDP = (
    str(SAMPLES / n) for n in ("face.afm", "speech.fap", "head.obj", "head.fdp")
)

#: Values of every JSON type and the strings that mean something to some column.
VALUES = [None, True, False, 0, -1, 1.5, 1e308, 10**30, "", "x", "320x240", "0x0", "front",
          "#ff00ff", "1,2,3", "nan", "inf", "1e400", [], [1], [320, 240], [1, 2, 3], {"a": 1},
          "\x00", "a" * 5000, FACE, STREAM, MESH, FDP, "o.mp4", "o.gif", "o.afm", "o.json", "/",
          "..", "~", "3 31", "3;99", [3, 31], [True], ["a"], "0,0,1:0,0,0"]  # fmt: skip


def seeds() -> list[Path]:
    """Job files of both kinds, written once into the temporary folder (their paths are this
    checkout's samples, so that the readers get past the checks of the files)."""
    folder = Path(tempfile.gettempdir()) / "afmplay-fuzz-jobs"
    folder.mkdir(exist_ok=True)
    files = {
        "render.csv": "face,stream,audio,output,size,camera,end,quality,fps,frames_dir\n"
        f"{FACE},{STREAM},{SAMPLES / 'speech.wav'},a.mp4,320x240,front,2.5,23,25,fr\n"
        f"{FACE},{SAMPLES / 'demo.fap'},,b.gif,64x48,0,0,10:0,0,0:0,1,0:30,1,,,\n",
        "render.jsonl": json.dumps({"face": FACE, "text": "Hello", "voice": "en", "rate": 170,
                                    "output": "h.mp4", "size": [320, 240]}) + "\n"
        + json.dumps({"model": FACE, "stream": STREAM, "frames_dir": "e", "start": 1, "end": 2,
                      "camera": "profile_left", "anti_aliasing": "fxaa"}) + "\n",
        "build.csv": "mesh,fdp,output,parts,report,faps,low_level_only,lattice,allow_missing\n"
        f"{MESH},{FDP},m.afm,{MESH};{MESH},r.json,3 31,yes,800,no\n",
    }  # fmt: skip
    for name, text in files.items():
        (folder / name).write_text(text)
    return [folder / name for name in files]


def mutate(data: bytes, rng: random.Random) -> bytes:
    if rng.random() < 0.5:
        return fuzz_fap.mutate(data, rng)
    columns = rng.choice([(*RENDER_COLUMNS, "model"), BUILD_COLUMNS])
    rows = []
    for _ in range(rng.randint(1, 3)):
        row = {c: rng.choice(VALUES) for c in rng.sample(columns, rng.randint(1, len(columns)))}
        if rng.random() < 0.7:  # most rows name real inputs, so that the other columns are read
            base = {"face": FACE, "stream": STREAM} if "face" in columns else {"mesh": MESH}
            row.update(base if "face" in columns else {**base, "fdp": FDP, "output": "m.afm"})
        rows.append(json.dumps(row))
    return ("\n".join(rows) + "\n").encode()


def run(path: Path) -> object:
    out = path.parent / "out"
    answers = []
    for reader in (read_jobs, read_build_jobs):
        try:
            answers.append(len(reader(path, out)))
        except JobFileError as error:
            answers.append(error)
    return answers


TARGETS = {
    "jobs": fuzz_core.Target(
        name="jobs", seeds=seeds, mutate=mutate, suffix=".csv", run=run, allowed=(JobFileError,)
    )
}
