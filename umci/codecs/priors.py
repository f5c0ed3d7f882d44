"""Starting probabilities of DEBT's contexts, trained on pictures that are not benchmarked.

Made by ``bench/train_priors.py`` from the pictures bundled with scikit-image (none
of them underwater, so the underwater benchmark stays unseen): for each context, the
share of zeros it coded over all training images and budgets. Encoder and decoder
start every context from these instead of 1/2, worth :data:`WEIGHT` observations.
Regenerate after changing the contexts (a test checks the table's length).
"""

from __future__ import annotations

import functools

import numpy as np

#: How many observations the prior is worth before the image's own statistics take over.
WEIGHT = 32

#: Probability of a zero per context, in 1/65536 (empty: untrained, start from 1/2).
# fmt: off
P0: tuple[int, ...] = (
    37227, 55633, 51240, 53872, 48385, 43419, 45431, 38310, 34611, 36415, 55994, 52403,
    53414, 47130, 39721, 42638, 35678, 29411, 33437, 37647, 27758, 31287, 29752, 32525,
    42781, 28732, 35287, 45778, 55174, 45395, 38404, 50204, 45523, 38021, 32768, 32768,
    32768, 32768, 32768, 32768, 42673, 24287, 53591, 36404, 52591, 43031, 45744, 23277,
    54752, 33407, 51371, 26549, 57599, 24945, 57480, 28788, 53360, 19268, 32768, 32768,
    32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768,
    32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768,
    32768, 32768, 32768, 32768, 42462, 26883, 52574, 33774, 50012, 44746, 49027, 25324,
    53990, 32805, 54658, 32794, 63670, 32499, 58480, 30606, 57388, 27366, 32768, 32768,
    32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768,
    32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768, 32768,
)
# fmt: on


@functools.lru_cache(maxsize=1)
def prior_p0() -> np.ndarray | None:
    """:data:`P0` as an array, or None while untrained."""
    return np.array(P0, np.int64) if P0 else None
