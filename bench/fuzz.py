"""Fuzzing the readers: hostile variants of the project's own files, each read in a bounded worker.

    python bench/fuzz.py --cases 100000 --seed 1 [--target fap] [--jobs 2] [--save DIR]
    python bench/fuzz.py --replay DIR/fap-000123.fap
    python bench/fuzz.py --list

Targets come from `fuzz_fap` and, where present, `fuzz_models` and `fuzz_jobs` (each a ``TARGETS`` dict of
`fuzz_core.Target`); ``--module FILE`` adds another. Case ``i`` goes to the chosen targets in turn;
its input is the target's ``mutate`` of one of its seed files, both drawn from a generator seeded
by (``--seed``, target, ``i``), so a run is repeated exactly by its seed and a case can be made
again from its number alone.

Cases run in ``--jobs`` long-lived worker processes, each limited to ``--memory-mb`` of address
space (RLIMIT_AS) and ``--timeout`` seconds a case (an alarm in the worker; the parent kills a
worker that does not answer soon after). A case conforms when the target's ``run`` returns or
raises one of its ``allowed`` errors. Anything else is non-conforming: another exception, a
MemoryError, a timeout, a worker killed by a signal (which is then restarted). Each non-conforming
case is saved to ``--save`` (default: a new temporary folder) as the input file and a ``.txt`` with
what happened, to replay with ``--replay``. The last line is ``N cases, K non-conforming``; the
exit status is 1 when K > 0.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import importlib.util
import json
import os
import random
import resource
import selectors
import signal
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from fuzz_core import Target

START_SECONDS = 600.0  # how long a worker may take to start (imports, compiling on a cold cache)
LOG_TAIL = 4000  # characters of a dead worker's stderr kept in its case's report
_PR_SET_PDEATHSIG = 1  # prctl option (linux/prctl.h)


# -- targets and cases -------------------------------------------------------------------------


def load_targets(modules: list[str]) -> dict[str, Target]:
    """Every target: fuzz_fap's, fuzz_models' where present, and those of ``modules`` (files)."""
    import fuzz_fap

    targets = dict(fuzz_fap.TARGETS)
    for name in ("fuzz_models", "fuzz_jobs"):
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as error:
            if error.name != name:
                raise  # it is there, and broken: say so
        else:
            targets.update(module.TARGETS)
    for path in modules:
        spec = importlib.util.spec_from_file_location(Path(path).stem, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        targets.update(module.TARGETS)
    return targets


_seed_files: dict[str, list[tuple[Path, bytes]]] = {}


def seed_files(target: Target) -> list[tuple[Path, bytes]]:
    """A target's seed files and their bytes, read once."""
    if target.name not in _seed_files:
        _seed_files[target.name] = [(path, path.read_bytes()) for path in sorted(target.seeds())]
    return _seed_files[target.name]


def make_case(target: Target, seed: int, case: int) -> tuple[Path, bytes]:
    """Case ``case`` of ``target`` under ``seed``: (its seed file, its input). Deterministic."""
    rng = random.Random(f"{seed}/{target.name}/{case}")
    seeds = seed_files(target)
    if not seeds:
        raise SystemExit(f"fuzz: target {target.name} has no seed files")
    origin, data = rng.choice(seeds)
    return origin, target.mutate(data, rng)


def outcome_of(target: Target, path: Path) -> tuple[bool, str]:
    """Run one case in this process: (conforming, what happened)."""
    try:
        target.run(path)
    except target.allowed as error:
        return True, f"{type(error).__name__}: {error}"[:300]
    except BaseException as error:  # noqa: BLE001 (anything else is what the fuzzer looks for)
        if isinstance(error, KeyboardInterrupt) and not isinstance(error, CaseTimeout):
            raise
        return False, "".join(traceback.format_exception(error))
    return True, "read"


class CaseTimeout(KeyboardInterrupt):
    """Raised in a worker by its alarm (a BaseException, so that no ``except Exception`` in the
    code under test swallows it)."""


# -- the worker --------------------------------------------------------------------------------


def _die_with_parent() -> None:
    """Have the kernel kill this worker when its parent dies, even in the middle of a case (a
    case that hangs never reads its closed standard input). Linux only; elsewhere a no-op."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() == 1:  # the parent died before that took effect
        os._exit(1)


def worker(args: argparse.Namespace) -> None:
    """Answer cases read from standard input, one JSON line each, until it closes."""
    _die_with_parent()
    # The protocol has standard output to itself: anything the code under test prints goes to
    # standard error (the worker's log) instead.
    channel = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    import faulthandler

    faulthandler.enable()  # a crash leaves its traceback in the log
    warnings.simplefilter("ignore")
    targets = load_targets(args.module)
    limit = args.memory_mb * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    channel.write(json.dumps({"ready": True}) + "\n")

    def alarm(signum, frame):
        raise CaseTimeout(f"case took longer than {args.timeout:g} s")

    signal.signal(signal.SIGALRM, alarm)
    folder = Path(tempfile.mkdtemp(prefix="fuzz-worker-"))
    try:
        for line in sys.stdin:
            request = json.loads(line)
            target = targets[request["target"]]
            _, data = make_case(target, args.seed, request["case"])
            path = folder / f"case{target.suffix}"
            path.write_bytes(data)
            signal.alarm(max(1, round(args.timeout)))
            try:
                conforming, what = outcome_of(target, path)
            finally:
                signal.alarm(0)
            # After a MemoryError its heap may be in pieces: it leaves, and says so, so that the
            # parent starts a new one rather than send it another case.
            leaving = not conforming and "MemoryError" in what
            answer = {"case": request["case"], "ok": conforming, "what": what, "leaving": leaving}
            channel.write(json.dumps(answer) + "\n")
            if leaving:
                break
    finally:
        for leftover in folder.iterdir():
            leftover.unlink()
        folder.rmdir()


# -- the parent --------------------------------------------------------------------------------


@dataclass
class Worker:
    process: subprocess.Popen
    log: Path
    ready: bool = False  # it has started and said so
    case: tuple[str, int] | None = None  # (target, case) it is working on
    deadline: float = 0.0  # to start, or to answer its case


@dataclass
class Results:
    done: int = 0
    failures: dict[tuple[str, int], str] = field(default_factory=dict)


class Pool:
    """``jobs`` workers; each case goes to an idle one, and a dead one is replaced.

    A worker has at most one case at a time, so at most one line is on its way from it.
    """

    def __init__(self, args: argparse.Namespace, folder: Path) -> None:
        self.args = args
        self.folder = folder
        self.selector = selectors.DefaultSelector()
        self.workers = [self._start(k) for k in range(args.jobs)]

    def _start(self, number: int) -> Worker:
        log = self.folder / f"worker-{number}.log"
        command = [sys.executable, __file__, "--worker", "--seed", str(self.args.seed)]
        command += ["--memory-mb", str(self.args.memory_mb), "--timeout", str(self.args.timeout)]
        for module in self.args.module:
            command += ["--module", str(Path(module).resolve())]
        environment = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
        environment.setdefault("NUMBA_NUM_THREADS", "1")
        with open(log, "wb") as handle:
            process = subprocess.Popen(
                command,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=handle,
                text=True,
                bufsize=1,
                env=environment,
                cwd=Path(__file__).parent,
            )
        worker = Worker(process, log, deadline=time.monotonic() + START_SECONDS)
        self.selector.register(process.stdout, selectors.EVENT_READ, worker)
        return worker

    def _replace(self, worker: Worker) -> None:
        self.selector.unregister(worker.process.stdout)
        with contextlib.suppress(ProcessLookupError):
            worker.process.kill()
        worker.process.wait()
        index = self.workers.index(worker)
        self.workers[index] = self._start(index)

    def run(self, cases: list[tuple[str, int]], results: Results, progress) -> None:
        pending = list(reversed(cases))
        while True:
            for worker in self.workers:
                if worker.ready and worker.case is None and pending:
                    self._send(worker, pending.pop())
            waiting = [w for w in self.workers if w.case is not None or not w.ready]
            if not pending and all(w.case is None for w in self.workers):
                return
            timeout = max(0.0, min(w.deadline for w in waiting) - time.monotonic())
            for key, _ in self.selector.select(timeout):
                self._answer(key.data, results)
            now = time.monotonic()
            for worker in list(self.workers):
                if now <= worker.deadline:
                    continue
                if not worker.ready:
                    raise SystemExit(f"fuzz: a worker did not start\n{self._log_tail(worker)}")
                if worker.case is not None:
                    seconds = self.args.timeout + self.args.grace
                    self._fail(worker, results, f"no answer in {seconds:g} s: worker killed")
            progress(results)

    def _send(self, worker: Worker, case: tuple[str, int]) -> None:
        worker.case = case
        worker.deadline = time.monotonic() + self.args.timeout + self.args.grace
        try:
            worker.process.stdin.write(json.dumps({"target": case[0], "case": case[1]}) + "\n")
            worker.process.stdin.flush()
        except BrokenPipeError:
            pass  # it died between cases: its read sees the end

    def _answer(self, worker: Worker, results: Results) -> None:
        """Take one line from ``worker``, or its death."""
        line = worker.process.stdout.readline()
        if not line:
            if not worker.ready:
                raise SystemExit(f"fuzz: a worker failed to start\n{self._log_tail(worker)}")
            code = worker.process.wait()
            how = f"signal {signal.Signals(-code).name}" if code < 0 else f"exit status {code}"
            self._fail(worker, results, f"worker died ({how})\n{self._log_tail(worker)}")
            return
        answer = json.loads(line)
        if answer.get("ready"):
            worker.ready = True
            return
        results.done += 1
        if not answer["ok"]:
            results.failures[worker.case] = answer["what"]
        worker.case = None
        if answer["leaving"]:
            self._replace(worker)

    def _fail(self, worker: Worker, results: Results, what: str) -> None:
        results.done += 1
        results.failures[worker.case] = what
        worker.case = None
        self._replace(worker)

    @staticmethod
    def _log_tail(worker: Worker) -> str:
        return worker.log.read_text(errors="replace")[-LOG_TAIL:]

    def close(self) -> None:
        for worker in self.workers:
            with contextlib.suppress(BrokenPipeError, OSError):
                worker.process.stdin.close()
        for worker in self.workers:
            try:
                worker.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                worker.process.kill()
                worker.process.wait()


def save(targets: dict[str, Target], args: argparse.Namespace, failures: dict) -> Path:
    """Each non-conforming case's input and report, in ``--save`` (or a new temporary folder)."""
    folder = Path(args.save) if args.save else Path(tempfile.mkdtemp(prefix="fuzz-"))
    folder.mkdir(parents=True, exist_ok=True)
    for (name, case), what in sorted(failures.items()):
        target = targets[name]
        origin, data = make_case(target, args.seed, case)
        stem = folder / f"{name}-{case:06d}"
        stem.with_suffix(target.suffix).write_bytes(data)
        stem.with_suffix(".txt").write_text(
            f"target: {name}\nseed: {args.seed}\ncase: {case}\nfrom: {origin}\n\n{what}\n"
        )
    return folder


def summary(what: str) -> str:
    """One line for a report: the exception a traceback ends with, or how a worker ended."""
    lines = what.strip().splitlines() or [""]
    return lines[-1] if lines[0].startswith("Traceback") else lines[0]


def campaign(args: argparse.Namespace) -> int:
    targets = load_targets(args.module)
    chosen = args.target or sorted(targets)
    unknown = [name for name in chosen if name not in targets]
    if unknown:
        raise SystemExit(f"fuzz: no target {', '.join(unknown)} (there are: {', '.join(targets)})")
    cases = [(chosen[i % len(chosen)], i) for i in range(args.cases)]
    results = Results()
    start = time.monotonic()
    step = max(1, args.cases // 10)
    shown = [0]

    def progress(results: Results) -> None:
        if results.done >= shown[0] + step:
            shown[0] = results.done - results.done % step
            rate = results.done / max(time.monotonic() - start, 1e-9)
            print(
                f"  {results.done:,}/{args.cases:,} cases, {len(results.failures)} non-conforming, "
                f"{rate:,.0f} cases/s",
                file=sys.stderr,
                flush=True,
            )

    with tempfile.TemporaryDirectory(prefix="fuzz-logs-") as logs:
        pool = Pool(args, Path(logs))
        try:
            pool.run(cases, results, progress)
        finally:
            pool.close()
    seconds = time.monotonic() - start
    print(f"targets {', '.join(chosen)}; seed {args.seed}; {seconds:.1f} s with {args.jobs} jobs")
    if results.failures:
        folder = save(targets, args, results.failures)
        for (name, case), what in sorted(results.failures.items()):
            print(f"non-conforming: {name} case {case}: {summary(what)}")
        print(f"saved to {folder} (replay: python bench/fuzz.py --replay FILE)")
    print(f"{args.cases} cases, {len(results.failures)} non-conforming")
    return 1 if results.failures else 0


def replay(args: argparse.Namespace) -> int:
    targets = load_targets(args.module)
    failed = 0
    for name in args.replay:
        path = Path(name)
        report = path.with_suffix(".txt")
        target_name = args.target[0] if args.target else None
        if target_name is None and report.exists():
            first = report.read_text().splitlines()[0]
            target_name = first.removeprefix("target: ").strip()
        if target_name is None:
            target_name = path.name.split("-")[0]
        if target_name not in targets:
            raise SystemExit(f"fuzz: cannot tell the target of {path}: give --target")
        conforming, what = outcome_of(targets[target_name], path)
        print(f"{path}: {'conforming' if conforming else 'NON-CONFORMING'} ({target_name})")
        if not conforming:
            print(what)
            failed += 1
    return 1 if failed else 0


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--cases", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--target", action="append", help="a target to fuzz (repeat for several; default: all)"
    )
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--save", help="folder for non-conforming cases (default: a temporary one)")
    parser.add_argument("--timeout", type=float, default=20.0, help="seconds a case may take")
    parser.add_argument(
        "--grace", type=float, default=5.0, help="seconds past --timeout before a worker is killed"
    )
    parser.add_argument("--memory-mb", type=int, default=2048, help="address space of a worker")
    parser.add_argument("--module", action="append", default=[], help="a file with more TARGETS")
    parser.add_argument("--replay", nargs="+", metavar="FILE", help="run saved cases here")
    parser.add_argument("--list", action="store_true", help="list the targets and their seeds")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args)
    elif args.list:
        for name, target in sorted(load_targets(args.module).items()):
            print(f"{name}: {len(target.seeds())} seed files ({target.suffix})")
    elif args.replay:
        sys.exit(replay(args))
    else:
        if args.jobs < 1 or args.cases < 0:
            raise SystemExit("fuzz: --jobs must be at least 1 and --cases at least 0")
        sys.exit(campaign(args))


if __name__ == "__main__":
    main()
