"""A deterministic procedural human head for MPEG-4 facial animation.

>>> from afm.head import generate_head
>>> head = generate_head(vertices=2000)
>>> sorted(head.parts)
['eye_l', 'eye_r', 'skin', 'teeth_lower', 'teeth_upper', 'tongue']

See :func:`generate_head` for units, axes and origin; :mod:`afm.head.fdps` for the feature point choices.
Only numpy/scipy are imported here; :func:`render_head_views` imports pyvista when called.
"""

from .generate import generate_head
from .model import Head
from .proportions import HeadProportions
from .render import render_head_views

__all__ = ["Head", "HeadProportions", "generate_head", "render_head_views"]
