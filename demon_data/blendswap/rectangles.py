"""Rectangles of a grid mask: the camera boxes that cover a camera space seen from above."""

from __future__ import annotations

import numpy as np


def largest_rectangle(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """Cell range ``(x0, x1, y0, y1)`` of the largest all-true rectangle in ``mask`` (None: empty)."""
    best, best_area = None, 0
    heights = np.zeros(mask.shape[1], np.int64)
    for x in range(mask.shape[0]):
        heights = np.where(mask[x], heights + 1, 0)
        stack: list[int] = []  # column indices with increasing heights
        for y in range(mask.shape[1] + 1):
            h = heights[y] if y < mask.shape[1] else 0
            while stack and heights[stack[-1]] >= h:
                top = stack.pop()
                left = stack[-1] + 1 if stack else 0
                area = int(heights[top]) * (y - left)
                if area > best_area:
                    best_area, best = area, (x - int(heights[top]) + 1, x + 1, left, y)
            stack.append(y)
    return best


def cover_with_rectangles(mask: np.ndarray, max_boxes: int, min_share: float) -> list[tuple[int, int, int, int]]:
    """Up to ``max_boxes`` disjoint all-true rectangles covering ``mask``, largest first; a
    rectangle smaller than ``min_share`` of the mask's cells is left out."""
    remaining, total, rectangles = mask.copy(), int(mask.sum()), []
    while len(rectangles) < max_boxes and remaining.any():
        rectangle = largest_rectangle(remaining)
        x0, x1, y0, y1 = rectangle
        if rectangles and (x1 - x0) * (y1 - y0) < min_share * total:
            break
        rectangles.append(rectangle)
        remaining[x0:x1, y0:y1] = False
    return rectangles
