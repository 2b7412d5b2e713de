"""Finding an offscreen OpenGL that works, before VTK creates a window.

VTK picks its OpenGL window class from ``VTK_DEFAULT_OPENGL_WINDOW`` when it creates a window. A
class whose library is missing or broken does not raise: it segfaults (OSMesa without libOSMesa,
an empty variable, an X window with a dead display that falls back to OSMesa). So each candidate
is first tried in a subprocess that renders one tiny frame and reads it back; the first that
works is chosen, the variable is set for this process, and the answer is cached.

Order: EGL (headless, works with Mesa's llvmpipe and with GPU drivers), then OSMesa (only where
libOSMesa exists), then X (only when ``DISPLAY`` is set). ``AFMPLAY_BACKEND=egl|osmesa|x`` limits
the search to one of them.
"""

from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

#: Backend name -> the VTK window class that implements it, in the order they are tried.
WINDOW_CLASSES = {
    "egl": "vtkEGLRenderWindow",
    "osmesa": "vtkOSOpenGLRenderWindow",
    "x": "vtkXOpenGLRenderWindow",
}

INSTALL_HINT = (
    "install an offscreen OpenGL: on Debian/Ubuntu `apt-get install libegl1 libegl-mesa0 "
    "libgl1-mesa-dri` (EGL, preferred) or `apt-get install libosmesa6` (OSMesa)"
)

PROBE_TIMEOUT = 60.0

# Runs in the subprocess: make a window of the asked-for class, render a red frame, read it back.
_PROBE = """
import sys
from vtkmodules.vtkCommonCore import vtkUnsignedCharArray
from vtkmodules.vtkRenderingCore import vtkRenderer, vtkRenderWindow
import vtkmodules.vtkRenderingOpenGL2  # noqa: F401
window = vtkRenderWindow()
if window.GetClassName() != sys.argv[1]:
    # VTK fell back to another class; rendering with it may crash, and it is not what was asked.
    print("VTK could not create a " + sys.argv[1], file=sys.stderr)
    sys.exit(3)
window.SetOffScreenRendering(1)
window.SetSize(8, 8)
renderer = vtkRenderer()
renderer.SetBackground(1.0, 0.0, 0.0)
window.AddRenderer(renderer)
window.Render()
pixels = vtkUnsignedCharArray()
window.GetPixelData(0, 0, 7, 7, 0, pixels, 0)
if (pixels.GetValue(0), pixels.GetValue(1), pixels.GetValue(2)) != (255, 0, 0):
    print("rendered frame came back wrong", file=sys.stderr)
    sys.exit(4)
renderer_line = [l for l in window.ReportCapabilities().splitlines() if "renderer string" in l]
print(renderer_line[0].split(":", 1)[1].strip() if renderer_line else "unknown")
window.Finalize()
"""


class BackendError(RuntimeError):
    """No offscreen OpenGL works on this machine; the message says what to install."""


@dataclass(frozen=True)
class Backend:
    """A working offscreen OpenGL: ``name`` (egl, osmesa, x), its VTK window class, the GL renderer."""

    name: str
    window_class: str
    gl_renderer: str

    def __str__(self) -> str:
        return f"{self.name.upper() if self.name != 'osmesa' else 'OSMesa'} ({self.gl_renderer})"


_lock = threading.Lock()
_cache: dict[tuple[str, ...], Backend | BackendError] = {}


def candidates() -> list[str]:
    """Backends worth probing here, in order (a backend whose library is absent is left out)."""
    forced = os.environ.get("AFMPLAY_BACKEND", "").strip().lower()
    if forced:
        if forced not in WINDOW_CLASSES:
            raise BackendError(
                f"AFMPLAY_BACKEND={forced!r} is not one of {', '.join(WINDOW_CLASSES)}"
            )
        return [forced]
    found = ["egl"]
    if _has_osmesa():
        found.append("osmesa")
    if os.environ.get("DISPLAY"):
        found.append("x")
    return found


def _has_osmesa() -> bool:
    """libOSMesa on the system or inside the VTK wheel: without it, OSMesa windows segfault."""
    if ctypes.util.find_library("OSMesa"):
        return True
    try:
        import vtkmodules  # the package only, not VTK's libraries

        folders = [Path(p) for p in vtkmodules.__path__]
    except ImportError:
        return False
    return any(folder.glob("libOSMesa*") for folder in folders) or any(
        (folder.parent / "vtk.libs").glob("libOSMesa*") for folder in folders
    )


def probe(name: str, timeout: float = PROBE_TIMEOUT) -> tuple[bool, str]:
    """Try backend ``name`` in a subprocess: (True, GL renderer) or (False, why it failed)."""
    window_class = WINDOW_CLASSES[name]
    env = dict(os.environ, VTK_DEFAULT_OPENGL_WINDOW=window_class)
    try:
        done = subprocess.run(
            [sys.executable, "-c", _PROBE, window_class],
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout,
            stdin=subprocess.DEVNULL,
        )
    except subprocess.TimeoutExpired:
        return False, f"no answer within {timeout:g} s"
    except OSError as error:
        return False, f"cannot start Python: {error}"
    if done.returncode == 0:
        return True, done.stdout.strip().splitlines()[-1] if done.stdout.strip() else "unknown"
    if done.returncode < 0:
        return False, f"crashed (signal {-done.returncode})"
    lines = [line for line in done.stderr.strip().splitlines() if line.strip()]
    return False, (lines[-1].strip() if lines else f"exit status {done.returncode}")[-200:]


def find_backend() -> Backend:
    """The first working backend (probed once per process; thread-safe). Raises `BackendError`."""
    order = tuple(candidates())
    with _lock:
        if order not in _cache:
            _cache[order] = _search(order)
        found = _cache[order]
    if isinstance(found, BackendError):
        raise BackendError(str(found))
    return found


def _search(order: tuple[str, ...]) -> Backend | BackendError:
    failures = []
    for name in order:
        works, detail = probe(name)
        if works:
            return Backend(name, WINDOW_CLASSES[name], detail)
        failures.append(f"{name}: {detail}")
    tried = "; ".join(failures)
    return BackendError(f"no offscreen OpenGL works here (tried {tried}); {INSTALL_HINT}")


def use_backend() -> Backend:
    """Find a working backend and make VTK create its windows with it (call before any window)."""
    backend = find_backend()
    os.environ["VTK_DEFAULT_OPENGL_WINDOW"] = backend.window_class
    return backend
