"""player: plays FAP streams on Animatable Face Models.

`Animator` gives vertex positions per frame (the embedded playback API, no rendering needed);
`Rig` is a model compiled for blending; `check_frames` and `check_targets` say whether every
frame it draws is a plausible face (`afm check`). Rendering and video output live in modules of their own,
which import VTK only when used.
"""

from player.animator import Animator, LiveAnimator, Pose
from player.blend import Rig, head_rotation, rotation_matrices
from player.checks import FrameChecks, check_frames, check_targets
from player.render import Renderer, RenderOptions

__all__ = [
    "Animator",
    "FrameChecks",
    "LiveAnimator",
    "Pose",
    "RenderOptions",
    "Renderer",
    "Rig",
    "check_frames",
    "check_targets",
    "head_rotation",
    "rotation_matrices",
]
