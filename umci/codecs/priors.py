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
    37226, 55634, 51241, 53872, 48385, 43418, 45432, 38308, 34613, 36418, 56000, 52403,
    53413, 47130, 39726, 42615, 35677, 29411, 33434, 37650, 27764, 31294, 29754, 32519,
    42772, 28732, 35302, 45767, 55180, 45392, 38402, 50204, 45523, 38028, 42671, 24289,
    53592, 36404, 52590, 43034, 45739, 23276, 54752, 33416, 51369, 26552, 49340, 24877,
    56943, 30013, 52522, 20463, 62476, 25011, 58904, 27149, 56064, 17373, 42450, 26905,
    52568, 33774, 50007, 44738, 49034, 25324, 53990, 32805, 54658, 32821, 59168, 32152,
    57915, 31675, 56692, 27594, 64698, 32796, 59170, 28804, 59074, 27003,
)
# fmt: on


@functools.lru_cache(maxsize=1)
def prior_p0() -> np.ndarray | None:
    """:data:`P0` as an array, or None while untrained."""
    return np.array(P0, np.int64) if P0 else None
