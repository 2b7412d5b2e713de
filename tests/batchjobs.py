"""Cheap jobs for the batch runner's tests (importable by its spawned worker processes)."""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class FileJob:
    """Writes ``text`` to ``output`` (atomically, like the project's writers), after ``sleep``
    seconds; ``action`` "fail" raises, "die" kills its own worker, "hang" sleeps ``sleep``
    seconds while a partial file is open. Each tells that it started."""

    output: Path
    text: str = "done"
    action: str = "write"
    sleep: float = 0.0
    affinity: str | None = None
    line: int = field(default=0, compare=False)

    @property
    def outputs(self) -> tuple[Path, ...]:
        return (self.output,)

    def run(self, control) -> dict:
        partial = self.output.with_name(f".{self.output.name}.{os.getpid()}.partial")
        control.tell(f"{self.output.name} started")
        if self.action == "fail":
            raise ValueError(f"{self.output.name}: this job fails")
        if self.action == "die":
            os.kill(os.getpid(), signal.SIGKILL)
        try:
            partial.write_text("half")
            deadline = time.monotonic() + self.sleep
            while time.monotonic() < deadline:
                control()
                time.sleep(0.02)
            partial.write_text(self.text)
            os.replace(partial, self.output)
        finally:
            partial.unlink(missing_ok=True)
        return {"pid": os.getpid(), "affinity": self.affinity}
