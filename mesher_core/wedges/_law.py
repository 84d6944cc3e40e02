"""The layer law: how cell heights grow from the wall to the edge of the stretched layer."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["LayerLaw", "longest_wall_face"]


def longest_wall_face(kinds, graph) -> float | None:
    """``H``: the longest wall face (wake faces when there is no wall); None without either."""
    kinds = np.asarray(kinds)
    for kind in ("wall", "wake"):
        faces = graph.segments[kinds[graph.segment_curve] == kind]
        if len(faces):
            return float(np.max(np.linalg.norm(graph.points[faces[:, 1]]
                                               - graph.points[faces[:, 0]], axis=1)))
    return None


@dataclass(frozen=True)
class LayerLaw:
    """Heights of the stretched cells (algorithm page, "Layer law").

    Parameters
    ----------
    thickness : float
        ``delta``, the thickness of the stretched layer.
    max_aspect_ratio : float
        ``Sigma``, the aspect ratio at the wall.
    longest_face : float
        ``H``, the longest wall face.
    law : {"exact", "supercircle"}
        ``exact`` interpolates the scale, ``v(d) = H/Sigma + (q - 1) d``; ``supercircle`` is the
        paper's law, ``sigma(xi) = 1 + (Sigma - 1)(1 - xi**c)**(1/c)``, ``v = H / sigma``.
    """

    thickness: float
    max_aspect_ratio: float
    longest_face: float
    law: str = "exact"

    @property
    def first_height(self) -> float:
        """``v0 = H / Sigma``."""
        return self.longest_face / self.max_aspect_ratio

    @property
    def growth(self) -> float:
        """``q = 1 + (H / delta)(1 - 1 / Sigma)``, the ratio of successive heights."""
        return 1.0 + (self.longest_face / self.thickness) * (1.0 - 1.0 / self.max_aspect_ratio)

    @property
    def n_layers(self) -> int:
        """``K = round(ln Sigma / ln q)``."""
        if self.max_aspect_ratio <= 1.0 or self.growth <= 1.0:
            return 0
        return max(1, int(round(math.log(self.max_aspect_ratio) / math.log(self.growth))))

    @functools.cached_property
    def supercircle_exponent(self) -> float:
        """The exponent ``c`` fitted so the layer interfaces of the geometric law get
        ``sigma = Sigma / q**(n-1)``: the mean of the per-interface solutions."""
        sigma_max, q, v0 = self.max_aspect_ratio, self.growth, self.first_height
        solutions = []
        for n in range(2, self.n_layers + 1):
            xi = v0 * (q ** (n - 1) - 1.0) / (q - 1.0) / self.thickness
            target = (sigma_max / q ** (n - 1) - 1.0) / (sigma_max - 1.0)
            if not (0.0 < xi < 1.0 and 0.0 < target < 1.0):
                continue
            # (1 - xi**c)**(1/c) decreases from 1 towards 0 as c falls: bisect on log c
            lo, hi = -8.0, 8.0
            for _ in range(100):
                mid = 0.5 * (lo + hi)
                c = math.exp(mid)
                value = (1.0 - xi ** c) ** (1.0 / c)
                if value > target:
                    hi = mid
                else:
                    lo = mid
            solutions.append(math.exp(0.5 * (lo + hi)))
        return float(np.mean(solutions)) if solutions else 1.0

    def height(self, distance, scale=1.0, face=None):
        """Cell height at wall distance ``distance``.

        Parameters
        ----------
        distance : array_like
            Wall distance of the nodes.
        scale : array_like
            Thinning (<= 1) of a layer squeezed between close bodies: it keeps its number of
            layers, its heights and thickness shrink together.
        face : array_like, optional
            The local boundary spacing h: the scale is ``max(H, h)`` (the page's
            ``v = max(H, h) / sigma``), so a wake whose faces grow past ``H`` tapers its layer
            with its own spacing instead of piling up cells of huge aspect ratio.
        """
        d = np.asarray(distance, dtype=np.float64)
        s = np.asarray(scale, dtype=np.float64)
        big = self.longest_face if face is None else np.maximum(self.longest_face,
                                                                np.asarray(face, dtype=np.float64))
        if self.law == "supercircle":
            c = self.supercircle_exponent
            xi = np.clip(d / (s * self.thickness), 0.0, 1.0)
            sigma = 1.0 + (self.max_aspect_ratio - 1.0) * (1.0 - xi ** c) ** (1.0 / c)
            return s * big / sigma
        growth = (big / self.thickness) * (1.0 - 1.0 / self.max_aspect_ratio)
        return s * big / self.max_aspect_ratio + growth * d
