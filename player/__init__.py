"""player: plays FAP streams on Animatable Face Models.

`Animator` gives vertex positions per frame (the embedded playback API, no rendering needed);
`Rig` is a model compiled for blending. Rendering and video output live in modules of their own,
which import VTK only when used.
"""

from player.animator import Animator, LiveAnimator, Pose
from player.blend import Rig, head_rotation, rotation_matrices
from player.render import Renderer, RenderOptions

__all__ = [
    "Animator",
    "LiveAnimator",
    "Pose",
    "RenderOptions",
    "Renderer",
    "Rig",
    "head_rotation",
    "rotation_matrices",
]
