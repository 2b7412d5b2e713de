"""The fuzz harness (bench/fuzz.py): a short seeded run of the fap target finds nothing, and the
runner catches every way a case can go wrong (tried on targets that misbehave on purpose)."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys

import pytest
from conftest import ROOT

BENCH = ROOT / "bench"
FUZZ = BENCH / "fuzz.py"


def fuzz(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(FUZZ), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )


@pytest.mark.slow
@pytest.mark.parametrize("target", ["fap", "jobs"])
def test_a_short_seeded_run_finds_nothing(target):
    result = fuzz("--cases", "300", "--seed", "1", "--target", target, "--jobs", "2")
    assert result.stdout.splitlines()[-1] == "300 cases, 0 non-conforming", (
        result.stdout + result.stderr
    )
    assert result.returncode == 0


@pytest.mark.slow
def test_the_runner_catches_every_way_a_case_goes_wrong_and_saves_it(tmp_path):
    subjects = ROOT / "tests" / "fuzzsubjects.py"
    names = ["reads", "allowed", "prints", "wrong-error", "hangs", "deaf", "blows-up", "crashes"]
    targets = [option for name in names for option in ("--target", name)]
    result = fuzz(
        "--module", str(subjects), *targets, "--cases", "16", "--seed", "5", "--jobs", "2",
        "--timeout", "1", "--grace", "1", "--memory-mb", "1024", "--save", str(tmp_path),
    )  # fmt: skip
    out = result.stdout
    assert out.splitlines()[-1] == "16 cases, 10 non-conforming", out + result.stderr
    assert result.returncode == 1
    # Cases go to the targets in turn: 3, 11 wrong error; 4, 12 hang; 5, 13 deaf; 6, 14 memory;
    # 7, 15 crash. The others conform, and the runner carries on after each death.
    lines = [line for line in out.splitlines() if line.startswith("non-conforming")]
    assert len(lines) == 10
    for case, words in [
        (3, "KeyError"),
        (4, "CaseTimeout: case took longer than 1 s"),
        (5, "no answer in 2 s: worker killed"),
        (6, "MemoryError"),
        (7, "worker died (signal SIGSEGV)"),
    ]:
        for again in (case, case + 8):
            name = names[again % len(names)]
            assert any(f"non-conforming: {name} case {again}: {words}" in line for line in lines)
            assert words in (tmp_path / f"{name}-{again:06d}.txt").read_text()
            assert (tmp_path / f"{name}-{again:06d}.bin").exists()
    replay = fuzz("--module", str(subjects), "--replay", str(tmp_path / "wrong-error-000003.bin"))
    assert replay.returncode == 1 and "NON-CONFORMING" in replay.stdout
    assert "KeyError" in replay.stdout


def test_cases_are_made_again_from_their_seed_and_number():
    sys.path.insert(0, str(BENCH))
    try:
        import fuzz as runner
        import fuzz_fap
    finally:
        sys.path.remove(str(BENCH))
    target = fuzz_fap.TARGETS["fap"]
    first = [runner.make_case(target, 7, case) for case in range(40)]
    assert first == [runner.make_case(target, 7, case) for case in range(40)]
    assert first != [runner.make_case(target, 8, case) for case in range(40)]
    assert len({data for _, data in first}) > 30  # the mutations vary


def test_targets_are_listed():
    result = fuzz("--list")
    listed = {line.split(":")[0] for line in result.stdout.splitlines()}
    # the fap target, the models' targets that bench/fuzz_models.py adds, and the job files'
    assert result.returncode == 0 and {"fap", "afm", "fdp", "mesh", "jobs"} <= listed


@pytest.mark.slow
def test_workers_die_with_their_parent(tmp_path):
    # A parent killed while its worker hangs in a case leaves no worker behind.
    import signal
    import time

    started = tmp_path / "started"
    parent = subprocess.Popen(
        [sys.executable, str(FUZZ), "--module", str(ROOT / "tests" / "fuzzsubjects.py")]
        + ["--target", "deaf", "--cases", "1", "--jobs", "1", "--timeout", "600"]
        + ["--save", str(tmp_path)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=ROOT,
        env=dict(os.environ, FUZZ_SUBJECTS_STARTED=str(started)),
    )
    for _ in range(1200):
        if started.exists() and started.read_text():
            break
        time.sleep(0.1)
    worker = int(started.read_text())
    assert worker in _children(parent.pid)
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    for _ in range(100):
        if not _alive(worker):
            break
        time.sleep(0.1)
    alive = _alive(worker)
    if alive:
        os.kill(worker, signal.SIGKILL)
    assert not alive


def _children(pid: int) -> list[int]:
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            with contextlib.suppress(OSError), open(f"/proc/{entry}/stat") as handle:
                if int(handle.read().rsplit(")", 1)[1].split()[1]) == pid:
                    found.append(int(entry))
    return found


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False
