"""STUB: replaced by the geometry loader. Contract in the docstrings below."""
from __future__ import annotations
from dataclasses import dataclass
import numpy as np

CURVE_KINDS = ("wall", "farfield", "wake", "boundary")

@dataclass(frozen=True, eq=False)
class Curve:
    name: str
    kind: str
    closed: bool
    points: np.ndarray  # (n, 2) float64, read-only; a repeated closing point is dropped

@dataclass(frozen=True)
class Layers:
    thickness: float
    max_aspect_ratio: float
    law: str = "exact"  # "exact" | "supercircle"

@dataclass(frozen=True, eq=False)
class BoundaryGraph:
    points: np.ndarray         # (P, 2) float64: unique boundary nodes (shared chain ends merged)
    segments: np.ndarray       # (S, 2) int64: node pairs, in each curve's direction
    segment_curve: np.ndarray  # (S,) int64: index into Geometry.curves
    curve_nodes: tuple         # per curve: int64 array of its node indices in order
    loop_segment: np.ndarray   # (S,) bool: True where the segment bounds the fluid (not a wake)

@dataclass(frozen=True, eq=False)
class Geometry:
    curves: tuple
    layers: Layers | None = None
    disconnect: tuple = ()
    tolerance: float = 0.6
    def boundary_graph(self) -> BoundaryGraph:
        raise NotImplementedError

def load_geometry(source):
    raise NotImplementedError
