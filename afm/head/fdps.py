"""The 84 MPEG-4 feature points: which part carries each, and on which side of the face it lies.

Sides follow the point descriptions (the face's own left = +x). Where the descriptions are uncertain (they
come from public implementations and Ahlberg's CANDIDE-3 report, not the ISO text, and leave these points
open) the choice made here is stated:

* 9.8-9.11 (teeth): 9.9 upper incisors' front face at the gum line, 9.10 upper incisal edge (front),
  9.8 upper incisal edge on the inner (lingual) side, 9.11 lower incisal edge (front); all on the midline;
* 6.3 is the tongue's left border (+x), 6.4 its right;
* 7.1 (top of the spine, the head's rotation centre) lies inside the neck; the point given is the skin
  vertex on the back midline of the neck at the skull base (the nape), straight behind it; the constructed
  pivot itself is ``Head.landmarks["neck_pivot"]``;
* 11.5 ("hair thickness over 11.4"): the head is bald, so 11.5 is the same vertex as 11.4;
* 3.13 / 3.9 ("upper / lower outer eyelid"): the outer contour of the lids, ~5 mm outside the margin, above
  and below the pupil; 3.1-3.4 are on the lid margin (the edge of the eye opening);
* 8.x lie on the outer lip contour (vermilion border), 2.2-2.9 on the lip edges at the slit.
"""

from __future__ import annotations

GROUP_SIZES = {2: 14, 3: 14, 4: 6, 5: 4, 6: 4, 7: 1, 8: 10, 9: 15, 10: 10, 11: 6}
ALL_FDPS = [f"{g}.{i}" for g, n in GROUP_SIZES.items() for i in range(1, n + 1)]

LEFT = {
    "2.4", "2.6", "2.8", "2.11", "2.13",
    "3.1", "3.3", "3.5", "3.7", "3.9", "3.11", "3.13",
    "4.1", "4.3", "4.5", "5.1", "5.3", "6.3",
    "8.3", "8.5", "8.7", "8.10",
    "9.1", "9.5", "9.7", "9.13",
    "10.1", "10.3", "10.5", "10.7", "10.9", "11.3",
}  # fmt: skip
MIDLINE = {"2.1", "2.2", "2.3", "2.10", "6.1", "6.2", "7.1", "8.1", "8.2",
           "9.3", "9.8", "9.9", "9.10", "9.11", "9.12", "9.15", "11.1", "11.4", "11.5", "11.6"}  # fmt: skip
# Right-hand partner of every left point.
MIRROR = {
    "2.4": "2.5", "2.6": "2.7", "2.8": "2.9", "2.11": "2.12", "2.13": "2.14",
    "3.1": "3.2", "3.3": "3.4", "3.5": "3.6", "3.7": "3.12", "3.9": "3.10", "3.11": "3.8", "3.13": "3.14",
    "4.1": "4.2", "4.3": "4.4", "4.5": "4.6", "5.1": "5.2", "5.3": "5.4", "6.3": "6.4",
    "8.3": "8.4", "8.5": "8.6", "8.7": "8.8", "8.10": "8.9",
    "9.1": "9.2", "9.5": "9.4", "9.7": "9.6", "9.13": "9.14",
    "10.1": "10.2", "10.3": "10.4", "10.5": "10.6", "10.7": "10.8", "10.9": "10.10", "11.3": "11.2",
}  # fmt: skip
RIGHT = set(MIRROR.values())


def side(name: str) -> int:
    """+1 for points on the face's left (x > 0), -1 right, 0 midline."""
    if name in LEFT:
        return 1
    if name in RIGHT:
        return -1
    if name in MIDLINE:
        return 0
    raise KeyError(name)


assert len(LEFT) + len(RIGHT) + len(MIDLINE) == len(ALL_FDPS) == 84
