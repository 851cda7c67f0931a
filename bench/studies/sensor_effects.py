"""Real-sensor effects on a rendered video, for the photo and pose studies: per-frame exposure
gain 0.93-1.07, Gaussian noise of 2 grey levels, JPEG quality 90 with 4:2:0 chroma, Kinect-like
depth noise 1.2 mm + 1.9 mm (z - 0.4)^2 quantised to mm, and reconstruction-like pose noise of
0.2 degrees and 5 mm."""

from __future__ import annotations

import cv2
import numpy as np
import torch

from demon_data import geometry


def degrade(images, depths, R, t, rng):
    """The video ``images``, ``depths``, poses ``R``, ``t`` with the module's sensor effects."""
    out_images, out_depths = [], []
    for image, depth in zip(images, depths):
        noisy = image.astype(np.float32) * rng.uniform(0.93, 1.07) + rng.normal(0, 2.0, image.shape)
        ok, jpeg = cv2.imencode(".jpg", np.clip(noisy, 0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 90])
        out_images.append(cv2.imdecode(jpeg, cv2.IMREAD_UNCHANGED))
        sigma = 0.0012 + 0.0019 * (depth - 0.4) ** 2
        out_depths.append(np.round((depth + rng.normal(0, 1, depth.shape) * sigma) * 1000) / 1000)
    noise = [geometry.angle_axis_to_matrix(torch.as_tensor(rng.normal(0, np.radians(0.2) / np.sqrt(3), 3)))
             for _ in R]
    R = np.stack([n.numpy() @ r for n, r in zip(noise, R)])
    t = t + rng.normal(0, 0.005 / np.sqrt(3), t.shape)
    return out_images, [d.astype(np.float32) for d in out_depths], R, t
