"""STUB: replaced by the engine dispatcher."""
from dataclasses import dataclass
ENGINES = ("frod", "triangle")
@dataclass(frozen=True)
class Progress:
    stage: str
    rows: int = 0
    nodes: int = 0
    triangles: int = 0
def available_engines(): return ENGINES
def generate(geometry, engine="frod", *, progress=None, should_cancel=None, max_triangles=None): raise NotImplementedError
