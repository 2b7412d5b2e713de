"""Batches: job files, the runner (local workers, Dask), resume, interrupts, and the two
commands (`afmplay batch`, `afm build-batch`)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from batchjobs import FileJob
from click.testing import CliRunner
from rendermodels import require_backend, sphere_model
from test_build import write_head

import afm
from afm.batch import JobFileError, is_complete, read_rows, run_jobs
from afm.builder.batch import read_build_jobs
from afm.cli import main as afm_main
from player.batch import RenderJob, read_jobs, render
from player.cli import main as afmplay_main

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "samples"
STREAMS = ("speech.fap", "expressions.fap", "demo.fap")


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


# -- job files ---------------------------------------------------------------------------------


def test_csv_and_json_lines_give_the_same_jobs(tmp_path):
    face, stream = SAMPLES / "face.afm", SAMPLES / "speech.fap"
    csv = write(
        tmp_path / "jobs.csv",
        f"# clips\nmodel,stream,output,size,camera,end\n{face},{stream},a.mp4,320x240,profile_left,1.5\n\n"
        f"{face},{stream},b.gif,,,\n",
    )
    lines = write(
        tmp_path / "jobs.jsonl",
        json.dumps({"face": str(face), "stream": str(stream), "output": "a.mp4", "size": [320, 240],
                    "camera": "profile_left", "end": 1.5}) + "\n"
        + json.dumps({"face": str(face), "stream": str(stream), "output": "b.gif"}) + "\n",
    )  # fmt: skip
    from_csv, from_json = read_jobs(csv, tmp_path / "out"), read_jobs(lines, tmp_path / "out")
    assert from_csv == from_json
    assert [j.line for j in from_csv] == [3, 5] and [j.line for j in from_json] == [1, 2]
    first = from_csv[0]
    assert first.size == (320, 240) and first.end == 1.5 and first.output == tmp_path / "out/a.mp4"
    assert from_csv[1].size == (640, 480) and from_csv[1].camera == "front"


def test_inputs_are_taken_from_the_job_file_folder(tmp_path):
    (tmp_path / "in").mkdir()
    for name in ("face.afm", "speech.fap"):
        (tmp_path / "in" / name).write_bytes((SAMPLES / name).read_bytes())
    jobs = read_jobs(write(tmp_path / "in/jobs.csv", "face,stream,output\nface.afm,speech.fap,x.mp4\n"),
                     tmp_path / "clips")  # fmt: skip
    assert jobs[0].face == tmp_path / "in/face.afm" and jobs[0].output == tmp_path / "clips/x.mp4"


def test_every_bad_row_is_named_before_anything_runs(tmp_path):
    face, stream = SAMPLES / "face.afm", SAMPLES / "speech.fap"
    jobs = write(
        tmp_path / "jobs.csv",
        "face,stream,output,size,quality,fps\n"
        f"{face},{stream},good.mp4,,,\n"
        f"{face},{stream},bad.mov,,,\n"
        f"{face},{stream},b.mp4,12x9000,,\n"
        f"{face},{stream},c.mp4,,x,\n"
        f"{face},{tmp_path}/nope.fap,d.mp4,,,\n"
        f"{face},{stream},good.mp4,,,\n"
        f"{face},,e.mp4,,,\n"
        f"{face},{stream},f.mp4,,,-3\n",
    )
    result = CliRunner().invoke(
        afmplay_main, ["batch", str(jobs), "--out-dir", str(tmp_path / "o")]
    )
    assert result.exit_code == 1 and "Traceback" not in result.output
    for line, text in [(3, "bad.mov"), (4, "12x9000"), (5, "quality"), (6, "nope.fap"),
                       (7, "also written by line 2"), (8, "either stream or text"), (9, "fps")]:  # fmt: skip
        assert f"jobs.csv: line {line}: " in result.output and text in result.output, result.output
    assert "line 2:" not in result.output
    assert not (tmp_path / "o").exists()  # nothing ran


def test_job_file_errors(tmp_path):
    with pytest.raises(JobFileError, match="no such job file"):
        read_rows(tmp_path / "none.csv")
    with pytest.raises(JobFileError, match="no jobs"):
        read_rows(write(tmp_path / "empty.csv", "# nothing\n\n"))
    with pytest.raises(JobFileError, match="line 2: not JSON"):
        read_rows(write(tmp_path / "j.jsonl", '{"face": "a"}\n{"face": \n'))
    with pytest.raises(JobFileError, match="line 3: 3 values for 2 columns"):
        read_rows(write(tmp_path / "c.csv", "face,output\na,b\na,b,c\n"))
    with pytest.raises(JobFileError, match="column output named twice"):
        read_rows(write(tmp_path / "d.csv", "output,output\na,b\n"))
    (tmp_path / "u.bin").write_bytes(b"face\n\xff\xfe")
    with pytest.raises(JobFileError, match="not UTF-8"):
        read_rows(tmp_path / "u.bin")
    misspelt = write(
        tmp_path / "m.csv",
        f"face,stream,output,sise\n{SAMPLES}/face.afm,{SAMPLES}/speech.fap,a.mp4,1x1\n",
    )
    with pytest.raises(JobFileError, match="line 2: unknown column sise"):
        read_jobs(misspelt)


def test_values_of_any_json_type_are_bad_rows_not_crashes(tmp_path):
    face, stream = str(SAMPLES / "face.afm"), str(SAMPLES / "speech.fap")
    rows = [
        {"face": face, "stream": stream, "output": "a.mp4", "camera": 5},
        {"face": face, "stream": stream, "output": "b.mp4", "size": {"w": 3}},
        {"face": face, "stream": stream, "output": "c.mp4", "background": [1]},
        {"face": face, "stream": "x" * 5000, "output": "d.mp4"},  # a name too long for the OS
        {"face": face, "stream": stream, "output": "e.mp4", "text": 5},
    ]
    jobs = write(tmp_path / "j.jsonl", "\n".join(json.dumps(r) for r in rows) + "\n")
    with pytest.raises(JobFileError) as caught:
        read_jobs(jobs)
    assert [p.split(":")[0] for p in caught.value.problems] == [f"line {n}" for n in range(1, 6)]
    builds = write(tmp_path / "b.jsonl", json.dumps(
        {"mesh": str(SAMPLES / "head.obj"), "fdp": str(SAMPLES / "head.fdp"), "output": "m.afm", "parts": [1, 2]}) + "\n")  # fmt: skip
    with pytest.raises(JobFileError, match="line 1: parts: 1 is not a file's path"):
        read_build_jobs(builds)
    huge = write(tmp_path / "h.csv", "face" + ",x" * 3 + '"' + "0" * 200_000 + "\n")
    with pytest.raises(JobFileError, match="line 1: the header"):
        read_rows(huge)


# -- complete outputs ----------------------------------------------------------------------------


@pytest.mark.slow
def test_complete_outputs_are_told_from_cut_ones(tmp_path):
    require_backend()
    jobs = [
        RenderJob(SAMPLES / "face.afm", tmp_path / "a.mp4", stream=SAMPLES / "demo.fap",
                  frames_dir=tmp_path / "f", size=(64, 48), end=0.3),
        RenderJob(SAMPLES / "face.afm", tmp_path / "a.gif", stream=SAMPLES / "demo.fap",
                  size=(64, 48), end=0.3),
    ]  # fmt: skip
    assert [r.status for r in render(jobs, workers=1)] == ["done", "done"]
    for path in (tmp_path / "a.mp4", tmp_path / "a.gif", tmp_path / "f", SAMPLES / "face.afm"):
        assert is_complete(path), path
        if path.is_file():
            cut = tmp_path / f"cut{path.suffix}"
            cut.write_bytes(path.read_bytes()[: path.stat().st_size - 7])
            assert not is_complete(cut), path
    (tmp_path / "f" / "frame_000001.png").unlink()
    assert not is_complete(tmp_path / "f") and not is_complete(tmp_path / "missing.mp4")


# -- the runner ----------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_failed_job_and_a_dead_worker_fail_alone(tmp_path):
    jobs = [FileJob(tmp_path / f"{i}.txt", text=str(i), line=i) for i in range(6)]
    jobs[1] = FileJob(tmp_path / "1.txt", action="fail", line=1)
    jobs[3] = FileJob(tmp_path / "3.txt", action="die", line=3)
    results = run_jobs(jobs, workers=2)
    assert [r.status for r in results] == ["done", "failed", "done", "failed", "done", "done"]
    # an error that is not the project's own is named with its type and keeps its traceback
    assert results[1].error == "ValueError: 1.txt: this job fails"
    assert "batchjobs.py" in results[1].details["traceback"]
    assert "worker process died (signal 9" in results[3].error
    assert sorted(p.name for p in tmp_path.iterdir()) == ["0.txt", "2.txt", "4.txt", "5.txt"]


def test_running_jobs_tell_their_progress(tmp_path):
    told = []
    jobs = [FileJob(tmp_path / f"{i}.txt") for i in range(3)]
    run_jobs(jobs, workers=2, on_progress=lambda job, text: told.append((job.output.name, text)))
    assert sorted(told) == [(f"{i}.txt", f"{i}.txt started") for i in range(3)]


def test_an_output_folder_that_cannot_be_made_fails_its_job_alone(tmp_path):
    (tmp_path / "file").write_text("not a folder")
    jobs = [FileJob(tmp_path / "file" / "a.txt"), FileJob(tmp_path / "ok" / "b.txt")]
    results = run_jobs(jobs, workers=1)
    assert [r.status for r in results] == ["failed", "done"]
    assert "file" in results[0].error and (tmp_path / "ok" / "b.txt").exists()


def test_an_unwritable_report_is_refused_before_anything_runs(tmp_path):
    jobs = write(
        tmp_path / "j.csv", f"face,stream,output\n{SAMPLES}/face.afm,{SAMPLES}/demo.fap,a.gif\n"
    )
    report = tmp_path / "no" / "such" / "report.json"
    result = CliRunner().invoke(
        afmplay_main,
        ["batch", str(jobs), "--out-dir", str(tmp_path / "o"), "--report", str(report)],
    )
    assert result.exit_code == 1 and "does not exist" in result.output
    assert not (tmp_path / "o").exists()


def test_an_idle_worker_is_given_a_job_of_a_model_it_has():
    from collections import OrderedDict, deque

    from afm.batch.runner import _LocalPool, _Worker

    pool = _LocalPool.__new__(_LocalPool)  # the choice alone: no processes
    first, second = _Worker(None, None, seen={"a"}), _Worker(None, None, seen={"b"})
    pool._workers = [first, second]

    def queues(**jobs):
        return OrderedDict((k, deque(v)) for k, v in jobs.items())

    assert pool._choose(first, queues(b=[0, 1], a=[2])) == 2  # its own model first
    assert pool._choose(first, queues(b=[0], c=[1])) == 1  # else one no other worker has
    assert pool._choose(first, queues(b=[0, 1])) == 0  # else the next: no worker stands idle
    left = queues(a=[0])
    pool._choose(first, left)
    assert not left  # an emptied model is forgotten


@pytest.mark.slow
def test_resume_runs_only_what_is_missing_or_cut(tmp_path):
    jobs = [FileJob(tmp_path / f"{i}.json", text="{}") for i in range(4)]
    assert [r.status for r in run_jobs(jobs, workers=2)] == ["done"] * 4
    (tmp_path / "1.json").unlink()
    (tmp_path / "2.json").write_text("{")  # cut short
    before = (tmp_path / "0.json").stat().st_mtime_ns
    results = run_jobs(jobs, workers=2, resume=True)
    assert [r.status for r in results] == ["skipped", "done", "done", "skipped"]
    assert (tmp_path / "0.json").stat().st_mtime_ns == before


INTERRUPTED_BATCH = """\
import signal, sys
signal.signal(signal.SIGINT, signal.default_int_handler)  # a shell's background job ignores it
sys.path.insert(0, {tests!r})
from pathlib import Path
from batchjobs import FileJob
from afm.batch import Interrupted, run_jobs

def run(out, client=None):
    jobs = [FileJob(out / f"{{i}}.txt", sleep=0.2 if i == 0 else 60) for i in range({count})]
    try:
        run_jobs(jobs, workers=None if client else 2, client=client)
    except Interrupted as stop:
        print("STATUS", *(r.status.replace(" ", "_") for r in stop.results))

if __name__ == "__main__":
    out = Path(sys.argv[1])
    if {dask}:
        from distributed import Client, LocalCluster
        with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
            with Client(cluster) as client:
                run(out, client)
    else:
        run(out)
    sys.exit(130)
"""


def interrupted_batch(tmp_path: Path, count: int, dask: bool) -> tuple[list[str], list[str]]:
    """Run ``count`` jobs (the first quick, the others a minute long) in two workers; once the
    first is done and two have partial files, Ctrl-C. Returns the statuses and the files left."""
    script = write(tmp_path / "run.py", INTERRUPTED_BATCH.format(
        tests=str(Path(__file__).parent), count=count, dask=dask))  # fmt: skip
    out = tmp_path / "out"
    out.mkdir()
    # Locally, Ctrl-C reaches the terminal's whole process group; a Dask client is signalled
    # alone (its cluster is elsewhere).
    process = subprocess.Popen([sys.executable, str(script), str(out)], stdout=subprocess.PIPE,
                               text=True, start_new_session=not dask)  # fmt: skip
    deadline = time.monotonic() + 90
    while not (out / "0.txt").exists() or len(list(out.glob(".*.partial"))) < 2:
        assert time.monotonic() < deadline and process.poll() is None
        time.sleep(0.05)
    if dask:
        process.send_signal(signal.SIGINT)
    else:
        os.killpg(process.pid, signal.SIGINT)
    output, _ = process.communicate(timeout=90)
    assert process.returncode == 130, output
    statuses = [line.split()[1:] for line in output.splitlines() if line.startswith("STATUS")]
    assert len(statuses) == 1, output
    return statuses[0], sorted(p.name for p in out.iterdir())


@pytest.mark.slow
def test_ctrl_c_stops_the_workers_and_leaves_no_partial_file(tmp_path):
    statuses, left = interrupted_batch(tmp_path, 5, dask=False)
    assert statuses == ["done", "interrupted", "interrupted", "not_run", "not_run"]
    assert left == ["0.txt"]  # no partial file
    # --resume afterwards runs only what is missing
    again = run_jobs([FileJob(tmp_path / "out" / f"{i}.txt") for i in range(5)], resume=True)
    assert [r.status for r in again] == ["skipped", "done", "done", "done", "done"]


@pytest.mark.slow
def test_ctrl_c_on_the_dask_path_stops_running_jobs_cleanly(tmp_path):
    pytest.importorskip("distributed", reason='the Dask extra: pip install "afmplay[dask]"')
    statuses, left = interrupted_batch(tmp_path, 4, dask=True)
    # the job not yet started sees the stop flag as it starts
    assert statuses == ["done", "interrupted", "interrupted", "interrupted"]
    assert left == ["0.txt"]


# -- afmplay batch ---------------------------------------------------------------------------------


def frames_of(folder: Path) -> list[bytes]:
    """The PNG files' bytes: our encoder is deterministic, so equal bytes are equal pictures."""
    return [p.read_bytes() for p in sorted(folder.glob("frame_*.png"))]


@pytest.mark.slow
def test_a_batch_gives_the_frames_of_separate_afmplay_runs(tmp_path):
    """12 jobs over 2 models and 3 streams, rendered by 2 workers, against 12 afmplay runs."""
    require_backend()
    ball = tmp_path / "ball.afm"
    afm.save(sphere_model(), ball)
    faces = (SAMPLES / "face.afm", ball)
    rows = ["face,stream,frames_dir,size,camera,end"]
    runs = []
    for face in faces:
        for stream in STREAMS:
            for camera in ("front", "three_quarter_left"):
                name = f"{face.stem}-{Path(stream).stem}-{camera}"
                rows.append(f"{face},{SAMPLES / stream},{name},64x48,{camera},0.3")
                runs.append((face, SAMPLES / stream, camera, name))
    jobs = write(tmp_path / "jobs.csv", "\n".join(rows) + "\n")
    result = CliRunner().invoke(
        afmplay_main, ["batch", str(jobs), "--out-dir", str(tmp_path / "batch"), "--workers", "2",
                       "--report", str(tmp_path / "report.json")],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "12 jobs: 12 done" in result.output
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["summary"]["done"] == 12 and len(report["jobs"]) == 12
    (tmp_path / "alone").mkdir()
    for k, (face, stream, camera, name) in enumerate(runs):
        alone = tmp_path / "alone" / name
        args = [str(face), str(stream), "--frames-dir", str(alone), "--size", "64x48",
                "--camera", camera, "--end", "0.3", "-q"]  # fmt: skip
        if k == 0:  # one run as its own process, as a user runs it; the others in this one
            command = [sys.executable, "-c", "from player.cli import main; main()", *args]
            done = subprocess.run(command, capture_output=True, text=True, timeout=300)
            assert done.returncode == 0, done.stderr
        else:
            played = CliRunner().invoke(afmplay_main, args)
            assert played.exit_code == 0, played.output
        ours, theirs = frames_of(tmp_path / "batch" / name), frames_of(alone)
        assert len(ours) == len(theirs) == 8
        assert ours == theirs, name


@pytest.mark.slow
def test_a_bad_job_fails_alone_and_is_reported(tmp_path):
    require_backend()
    garbled = write(tmp_path / "garbled.fap", "2.1 hello 25 10\n")
    jobs = write(
        tmp_path / "jobs.csv",
        "face,stream,output,size,end\n"
        f"{SAMPLES}/face.afm,{SAMPLES}/demo.fap,one.gif,64x48,0.2\n"
        f"{SAMPLES}/face.afm,{garbled},two.gif,64x48,0.2\n"
        f"{SAMPLES}/face.afm,{SAMPLES}/demo.fap,three.gif,64x48,0.2\n",
    )
    report = tmp_path / "report.json"
    out = tmp_path / "clips"
    args = ["batch", str(jobs), "--out-dir", str(out), "--report", str(report), "-j", "2"]
    result = CliRunner().invoke(afmplay_main, args)
    assert result.exit_code == 1
    assert "failed: line 3 (" in result.output and "garbled.fap" in result.output
    assert "3 jobs: 2 done, 1 failed" in result.output
    assert sorted(p.name for p in out.iterdir()) == ["one.gif", "three.gif"]
    statuses = [j["status"] for j in json.loads(report.read_text())["jobs"]]
    assert statuses == ["done", "failed", "done"]
    again = CliRunner().invoke(afmplay_main, [*args, "--resume"])
    assert again.exit_code == 1 and "2 skipped, 1 failed" in again.output
    quiet = CliRunner().invoke(afmplay_main, [*args, "--resume", "-q"])
    assert quiet.exit_code == 1 and "failed: line 3" in quiet.output and "jobs:" not in quiet.output


@pytest.mark.slow
def test_text_jobs_speak(tmp_path):
    require_backend()
    jobs = write(tmp_path / "jobs.jsonl", json.dumps(
        {"face": str(SAMPLES / "face.afm"), "text": "Hello.", "output": "hello.mp4", "size": "64x48"}) + "\n")  # fmt: skip
    results = render(read_jobs(jobs, tmp_path), workers=1)
    assert results[0].status == "done", results[0].error
    assert is_complete(tmp_path / "hello.mp4") and results[0].details["frames"] > 5


def test_batch_options(tmp_path):
    jobs = write(
        tmp_path / "j.csv", f"face,stream,output\n{SAMPLES}/face.afm,{SAMPLES}/demo.fap,a.gif\n"
    )
    both = CliRunner().invoke(
        afmplay_main, ["batch", str(jobs), "-j", "2", "--scheduler", "tcp://x:1"]
    )
    assert both.exit_code == 2 and "--workers" in both.output
    helped = CliRunner().invoke(afmplay_main, ["batch", "--help"])
    assert helped.exit_code == 0 and "frames_dir" in helped.output and "--resume" in helped.output
    assert "afmplay batch --help" in CliRunner().invoke(afmplay_main, ["--help"]).output


def test_scheduler_without_dask_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import fails as if not installed
    jobs = write(
        tmp_path / "j.csv", f"face,stream,output\n{SAMPLES}/face.afm,{SAMPLES}/demo.fap,a.gif\n"
    )
    result = CliRunner().invoke(
        afmplay_main, ["batch", str(jobs), "--scheduler", "tcp://127.0.0.1:1"]
    )
    assert result.exit_code == 1 and 'pip install "afmplay[dask]"' in result.output


@pytest.mark.slow
def test_the_dask_path_gives_the_same_frames(tmp_path):
    require_backend()
    distributed = pytest.importorskip(
        "distributed", reason='the Dask extra: pip install "afmplay[dask]"'
    )
    rows = ["face,stream,frames_dir,size,end"]
    rows += [f"{SAMPLES}/face.afm,{SAMPLES}/{s},{Path(s).stem},64x48,0.3" for s in STREAMS]
    rows.append(f"{SAMPLES}/face.afm,{tmp_path}/garbled.fap,bad,64x48,0.3")
    write(tmp_path / "garbled.fap", "not a fap file\n")
    jobs = write(tmp_path / "jobs.csv", "\n".join(rows) + "\n")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:  # fmt: skip
        result = CliRunner().invoke(
            afmplay_main,
            [
                "batch",
                str(jobs),
                "--out-dir",
                str(tmp_path / "dask"),
                "--scheduler",
                cluster.scheduler_address,
            ],
        )
    assert result.exit_code == 1 and "4 jobs: 3 done, 1 failed" in result.output
    assert "garbled.fap" in result.output
    local = render(read_jobs(jobs, tmp_path / "local")[:3], workers=1)
    assert [r.status for r in local] == ["done"] * 3
    for stream in STREAMS:
        name = Path(stream).stem
        ours = frames_of(tmp_path / "dask" / name)
        assert ours and ours == frames_of(tmp_path / "local" / name), name


# -- afm build-batch -----------------------------------------------------------------------------


@pytest.mark.slow
def test_build_batch_builds_each_head_and_fails_a_bad_one_alone(tmp_path):
    mesh, fdp = write_head(tmp_path, 500)
    write(tmp_path / "few.fdp", "2.1 0\n")
    jobs = write(
        tmp_path / "heads.csv",
        "mesh,fdp,output,faps,low_level_only,report\n"
        "head.obj,head.fdp,one.afm,31,yes,one.json\n"
        "head.obj,few.fdp,two.afm,31,yes,\n"
        "head.obj,head.fdp,three.afm,31;32,true,\n",
    )
    out = tmp_path / "models"
    result = CliRunner().invoke(
        afm_main, ["build-batch", str(jobs), "--out-dir", str(out), "-j", "2"]
    )
    assert result.exit_code == 1, result.output
    assert "3 jobs: 2 done, 1 failed" in result.output and "failed: line 3" in result.output
    assert sorted(p.name for p in out.iterdir()) == ["one.afm", "one.json", "three.afm"]
    assert set(afm.load(out / "three.afm").fap_targets) == {31, 32}
    assert json.loads((out / "one.json").read_text())["keys"][0]["fap"] == 31
    bad = write(tmp_path / "bad.csv", "mesh,fdp,output,faps\nhead.obj,head.fdp,x.obj,99\n")
    refused = CliRunner().invoke(afm_main, ["build-batch", str(bad)])
    assert refused.exit_code == 1 and "line 2: output" in refused.output
