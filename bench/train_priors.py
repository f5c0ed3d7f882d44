"""Train DEBT's context priors (umci/codecs/priors.py) on scikit-image's bundled pictures.

DEBT's contexts start from these probabilities instead of 1/2: learning a few
hundred contexts from scratch costs a noticeable share of a 500-byte image. The
training pictures are scikit-image's photographs (people, a cat, coffee, the moon,
textures, a retina, galaxies): none is underwater, so the benchmark on the
underwater photos stays unseen. Run after changing DEBT's contexts:

    pip install scikit-image
    python bench/train_priors.py --weight 8 > umci/codecs/priors.py
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from umci.codecs import bitplane, debt

PICTURES = (
    "astronaut", "camera", "chelsea", "coffee", "moon", "rocket",
    "brick", "grass", "gravel", "coins", "hubble_deep_field", "retina",
)  # fmt: skip
SIZES = ((320, 240), (352, 288), (640, 480))
BUDGETS = (300, 500, 1000, 2000, 4000)
TEMPLATE = Path(__file__).with_name("priors_template.py.txt")


def crop_resize(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Centre crop to the size's aspect ratio, then area resize (the benchmark's recipe)."""
    h, w = image.shape[:2]
    tw, th = size
    if w * th > h * tw:
        nw = h * tw // th
        image = image[:, (w - nw) // 2 : (w - nw) // 2 + nw]
    else:
        nh = w * th // tw
        image = image[(h - nh) // 2 : (h - nh) // 2 + nh]
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


def pictures() -> list[np.ndarray]:
    """The training pictures as uint8 BGR or grey arrays."""
    from skimage import data

    out = []
    for name in PICTURES:
        image = getattr(data, name)()
        if image.ndim == 3:
            image = cv2.cvtColor(image[:, :, :3], cv2.COLOR_RGB2BGR)
        out.append(np.ascontiguousarray(image.astype(np.uint8)))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weight", type=int, default=8, help="observations a prior is worth")
    args = parser.parse_args()
    tally = np.zeros((bitplane.N_CONTEXTS, 2), np.int64)
    for image in pictures():
        for size in SIZES:
            picture = crop_resize(image, size)
            for budget in BUDGETS:
                tally += debt.context_tallies(picture, budget)
                if picture.ndim == 3:
                    tally += debt.context_tallies(picture, budget, mono=False)
    p0 = ((tally[:, 0] + 1) << bitplane.PROB_BITS) // (tally.sum(axis=1) + 2)
    values = [f"{int(v)}," for v in p0]
    table = "\n".join("    " + " ".join(values[k : k + 12]) for k in range(0, len(values), 12))
    print(TEMPLATE.read_text().format(weight=args.weight, table=table), end="")


if __name__ == "__main__":
    main()
