"""Many clips at once: ``afmplay batch`` against one ``afmplay`` process a clip, and its Dask path
against its local workers, measured in the same run.

    python bench/bench_batch.py [--clips 40] [--seconds 4] [--size 320x240] [--workers 2] [--no-dask]

The clips are ``--seconds`` long at ``--size``: the two shipped models (samples/face.afm and the
MakeHuman head) playing the sample speech and stretches of the sample expressions, from five
cameras, as MP4 (H.264). Printed:

* afmplay, one process a clip, one after another: the baseline, start-up, loading, compiling
  the rig and opening a window each time;
* afmplay batch, ``--workers`` local processes: each worker compiles a model's rig and opens a
  window once, and the workers render side by side;
* the same jobs through `player.batch.render` on a Dask ``LocalCluster`` of ``--workers``
  processes of one thread (started before the clock starts, as a cluster would be), if the Dask
  extra is installed.

Targets: the batch at least 2x faster than the processes; Dask within 15% of the local workers.
Every clip of each way is checked to be a complete MP4.
"""

from __future__ import annotations

import argparse
import csv
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from _common import print_table  # noqa: E402

FACES = (ROOT / "samples/face.afm", ROOT / "samples/makehuman/face.afm")
#: (stream, start second): stretches of the samples that last at least 4 s
STRETCHES = (("speech.fap", 0.0), ("expressions.fap", 0.0), ("expressions.fap", 3.0),
             ("expressions.fap", 5.5))  # fmt: skip
CAMERAS = ("front", "three_quarter_left", "three_quarter_right", "profile_left", "profile_right")


def clips(count: int, seconds: float, size: str) -> list[dict]:
    rows = []
    for camera in CAMERAS:
        for face in FACES:
            for stream, start in STRETCHES:
                index = len(rows)
                rows.append({
                    "face": str(face), "stream": str(ROOT / "samples" / stream),
                    "output": f"clip{index:03d}.mp4", "size": size, "camera": camera,
                    "start": f"{start:g}", "end": f"{start + seconds:g}",
                })  # fmt: skip
    if count > len(rows):
        raise SystemExit(f"at most {len(rows)} different clips")
    return rows[:count]


def one_process_a_clip(rows: list[dict], out: Path) -> float:
    command = shutil.which("afmplay") or sys.exit("afmplay is not installed (pip install .)")
    started = time.perf_counter()
    for row in rows:
        subprocess.run(
            [command, row["face"], row["stream"], "-o", str(out / row["output"]), "--size",
             row["size"], "--camera", row["camera"], "--start", row["start"], "--end", row["end"],
             "-q"],
            check=True,
        )  # fmt: skip
    return time.perf_counter() - started


def write_jobs(rows: list[dict], path: Path) -> Path:
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


def local_batch(jobs: Path, out: Path, workers: int) -> float:
    command = shutil.which("afmplay")
    started = time.perf_counter()
    subprocess.run(
        [command, "batch", str(jobs), "--out-dir", str(out), "--workers", str(workers), "-q"],
        check=True,
    )
    return time.perf_counter() - started


def dask_batch(jobs: Path, out: Path, workers: int) -> float | None:
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        print('Dask is not installed (pip install "afmplay[dask]"): its line is left out')
        return None
    from player.batch import read_jobs, render

    with (
        LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                     dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):  # fmt: skip
        started = time.perf_counter()
        results = render(read_jobs(jobs, out), client=client)
        elapsed = time.perf_counter() - started
    failed = [r for r in results if r.status != "done"]
    if failed:
        raise SystemExit(f"Dask: {len(failed)} jobs did not finish: {failed[0].error}")
    return elapsed


def check_complete(folder: Path, rows: list[dict]) -> None:
    from afm.batch import is_complete

    missing = [r["output"] for r in rows if not is_complete(folder / r["output"])]
    if missing:
        raise SystemExit(f"{folder.name}: {len(missing)} clips missing or cut: {missing[:3]}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clips", type=int, default=40)
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--size", default="320x240")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-dask", action="store_true")
    args = parser.parse_args()
    rows = clips(args.clips, args.seconds, args.size)
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as scratch:
        scratch = Path(scratch)
        jobs = write_jobs(rows, scratch / "jobs.csv")
        folders = {name: scratch / name for name in ("processes", "local", "dask")}
        for folder in folders.values():
            folder.mkdir()
        # numba's caches and the OS's file cache warm, so that no way pays them alone
        one_process_a_clip(rows[:1], scratch)
        print(f"{len(rows)} clips of {args.seconds:g} s at {args.size}, {args.workers} workers")
        local = local_batch(jobs, folders["local"], args.workers)
        check_complete(folders["local"], rows)
        dask = None if args.no_dask else dask_batch(jobs, folders["dask"], args.workers)
        if dask is not None:
            check_complete(folders["dask"], rows)
        alone = one_process_a_clip(rows, folders["processes"])
        check_complete(folders["processes"], rows)
    table = [
        ("afmplay, one process a clip", f"{alone:.1f}", f"{alone / len(rows):.2f}", "1.00"),
        ("afmplay batch (local workers)", f"{local:.1f}", f"{local / len(rows):.2f}",
         f"{alone / local:.2f}"),
    ]  # fmt: skip
    if dask is not None:
        table.append(("player.batch on Dask LocalCluster", f"{dask:.1f}",
                      f"{dask / len(rows):.2f}", f"{alone / dask:.2f}"))  # fmt: skip
    print_table("batch vs one process a clip", ("way", "s", "s/clip", "speed-up"), table)
    print(f"\nbatch speed-up {alone / local:.2f}x (target >= 2)")
    if dask is not None:
        print(f"Dask / local time {dask / local:.2f} (target <= 1.15)")


if __name__ == "__main__":
    main()
