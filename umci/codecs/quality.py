"""How good a decoded image is, and the one way benchmark inputs are made.

The DEBT coder is judged against the anchor figures of the image-coding research
note, measured with 8-bit PSNR on 320x240 BT.601 luma made by one recipe; these
functions reproduce that PSNR and that recipe, so that a PSNR printed here can be
set beside an anchor. SSIM is the standard one of Wang et al. (2004). The note's
SSIM column came from scikit-image's default instead (a 7x7 uniform window), which
reads 0.005-0.015 lower at 0.5-2 KB, so compare SSIM with the note loosely.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import numpy.typing as npt

#: The operating point's frame size (width, height): what a MERBOTS-class camera
#: frame is scaled to before coding at 0.5-2 KB.
FRAME_SIZE = (320, 240)

_PEAK = 255.0
_SSIM_WINDOW = 11
_SSIM_SIGMA = 1.5
_SSIM_C1 = (0.01 * _PEAK) ** 2
_SSIM_C2 = (0.03 * _PEAK) ** 2


def psnr(ref: npt.NDArray[np.generic], test: npt.NDArray[np.generic]) -> float:
    """Peak signal-to-noise ratio in dB for 8-bit data; ``inf`` when the two are equal.

    Any pair of equal-shape arrays works (a whole image, its colour planes, or the
    pixels picked out by a mask), so ROI and background PSNR use the same function.
    """
    _check_same_shape(ref, test)
    if ref.size == 0:
        raise ValueError("PSNR of an empty set of pixels")
    diff = ref.astype(np.float64) - test.astype(np.float64)
    mse = float(np.mean(diff * diff))
    if mse == 0.0:
        return math.inf
    return 10.0 * math.log10(_PEAK * _PEAK / mse)


def ssim(ref: npt.NDArray[np.uint8], test: npt.NDArray[np.uint8]) -> float:
    """Mean SSIM (Wang et al. 2004): 11x11 Gaussian window, sigma 1.5, K1 0.01, K2 0.03.

    Only windows that lie wholly inside the image count (MATLAB ``filter2 'valid'``),
    as in the reference implementation. Colour (BGR) images are compared on their
    BT.601 luma, unrounded.
    """
    _check_same_shape(ref, test)
    x, y = _luma(ref), _luma(test)
    if min(x.shape) < _SSIM_WINDOW:
        raise ValueError(f"SSIM needs images of at least {_SSIM_WINDOW}x{_SSIM_WINDOW} pixels")

    def blur(a: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        out = cv2.GaussianBlur(a, (_SSIM_WINDOW, _SSIM_WINDOW), _SSIM_SIGMA)
        return np.asarray(out, dtype=np.float64)

    mu_x, mu_y = blur(x), blur(y)
    var_x = blur(x * x) - mu_x * mu_x
    var_y = blur(y * y) - mu_y * mu_y
    cov = blur(x * y) - mu_x * mu_y
    index = ((2 * mu_x * mu_y + _SSIM_C1) * (2 * cov + _SSIM_C2)) / (
        (mu_x * mu_x + mu_y * mu_y + _SSIM_C1) * (var_x + var_y + _SSIM_C2)
    )
    pad = _SSIM_WINDOW // 2
    return float(np.mean(index[pad:-pad, pad:-pad]))


def centre_crop_4_3(image: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    """The largest centred 4:3 part of ``image`` (photos come as 16:9, 1:1, 15:14...).

    Cropping rather than stretching keeps the geometry of objects, so that an ROI
    drawn on the result still matches the scene.
    """
    height, width = image.shape[:2]
    if width * 3 > height * 4:
        new_width = height * 4 // 3
        x0 = (width - new_width) // 2
        return image[:, x0 : x0 + new_width]
    new_height = width * 3 // 4
    y0 = (height - new_height) // 2
    return image[y0 : y0 + new_height]


def prepare(image: npt.NDArray[np.uint8], *, grey: bool = True) -> npt.NDArray[np.uint8]:
    """A photo as the anchors' coder input: centre 4:3 crop, area resize to 320x240, luma.

    This is the recipe of ``shared/underwater-images/README.md``; ``grey=False``
    keeps the BGR channels (for colour coding). A grey input stays grey.
    """
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
        raise ValueError(f"expected a grey or BGR image, got shape {image.shape}")
    resized = cv2.resize(centre_crop_4_3(image), FRAME_SIZE, interpolation=cv2.INTER_AREA)
    if grey and resized.ndim == 3:
        resized = cv2.cvtColor(resized, cv2.COLOR_BGR2GRAY)
    return np.ascontiguousarray(resized, dtype=np.uint8)


def _luma(image: npt.NDArray[np.uint8]) -> npt.NDArray[np.float64]:
    if image.ndim == 3:
        luma = cv2.cvtColor(image.astype(np.float32), cv2.COLOR_BGR2GRAY)
        return np.asarray(luma, dtype=np.float64)
    return image.astype(np.float64)


def _check_same_shape(ref: npt.NDArray[np.generic], test: npt.NDArray[np.generic]) -> None:
    if ref.shape != test.shape:
        raise ValueError(f"images differ in shape: {ref.shape} and {test.shape}")
