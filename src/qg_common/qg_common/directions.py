"""The name of a reversal by its direction, one spelling for every report and figure.

A reversal's direction d is the sign of the reference velocity after it (design.md): d = -1
is the paper's reversal from + to -, d = +1 the one from - to +.
"""

from __future__ import annotations

__all__ = ['direction_label']


def direction_label(direction: int) -> str:
    """'+ to -' for d < 0, '- to +' otherwise."""
    return '+ to -' if direction < 0 else '- to +'
