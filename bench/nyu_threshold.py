"""How NYU's frame-difference threshold (demon_data.sources.nyu.DEFAULT_THRESHOLD) was chosen.

No NYU data ships with the project, so the difference measure is calibrated on images with
natural-image statistics (amplitude spectrum 1/f, random phase, grey-level contrast 30 and
50 around 120) and Kinect-like sensor noise (sigma 2.5 grey levels). It prints the
difference of a frame to itself re-captured (the noise floor: the baseline), the
difference after a horizontal image motion of d pixels, and the ratio of the default
threshold to the noise floor. Run: ``.venv/bin/python bench/nyu_threshold.py``.
"""

import argparse
from pathlib import Path

import cv2
import numpy as np

from demon_data.cli import OneLineErrorParser
from demon_data.commands.common import count
from demon_data.errors import exit_on_bad_input
from demon_data.sources.nyu import DEFAULT_THRESHOLD, frame_difference

HEIGHT, WIDTH = 480, 640
NOISE = 2.5
SHIFTS = (0.5, 1, 2, 3, 5, 8)


def natural_image(seed: int) -> np.ndarray:
    """Zero-mean, unit-variance image with a 1/f amplitude spectrum."""
    rng = np.random.default_rng(seed)
    fy = np.fft.fftfreq(HEIGHT)[:, None]
    fx = np.fft.fftfreq(WIDTH)[None, :]
    f = np.hypot(fx, fy)
    f[0, 0] = 1.0
    spectrum = (rng.normal(size=(HEIGHT, WIDTH)) + 1j * rng.normal(size=(HEIGHT, WIDTH))) / f
    image = np.real(np.fft.ifft2(spectrum))
    return (image - image.mean()) / image.std()


def capture(base: np.ndarray, shift: float, rng) -> np.ndarray:
    moved = cv2.warpAffine(base, np.float32([[1, 0, shift], [0, 1, 0]]), (WIDTH, HEIGHT),
                           borderMode=cv2.BORDER_REFLECT)
    noisy = np.clip(np.round(moved + rng.normal(0, NOISE, moved.shape)), 0, 255).astype(np.uint8)
    return np.repeat(noisy[..., None], 3, axis=2)


def main(images: int = 3):
    rng = np.random.default_rng(1)
    print(f"threshold {DEFAULT_THRESHOLD} grey levels; noise sigma {NOISE}; {images} images per contrast")
    print("contrast  floor  " + "  ".join(f"{d:>5}px" for d in SHIFTS) + "  threshold/floor")
    for contrast in (30.0, 50.0):
        floors, rows = [], []
        for seed in range(images):
            base = np.clip(120 + contrast * natural_image(seed), 0, 255).astype(np.float32)
            reference = capture(base, 0.0, rng)
            floors.append(frame_difference(reference, capture(base, 0.0, rng)))
            rows.append([frame_difference(reference, capture(base, d, rng)) for d in SHIFTS])
        floor = float(np.mean(floors))
        cells = "  ".join(f"{v:7.2f}" for v in np.mean(rows, axis=0))
        print(f"{contrast:8.0f}  {floor:5.2f}  {cells}  {DEFAULT_THRESHOLD / floor:8.1f}")


if __name__ == "__main__":
    parser = OneLineErrorParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--images", type=count, default=3, metavar="N",
                        help="synthetic images per contrast, averaged (default 3)")
    with exit_on_bad_input(Path(__file__).name):
        main(parser.parse_args().images)
