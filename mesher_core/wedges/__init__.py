"""Stretched (Navier-Stokes) layers of the Frontal Delaunay Method: strings, layer law, wedges."""

from ._builder import WedgeLayers, build_wedges
from ._law import LayerLaw, longest_wall_face
from ._strings import String, build_strings

__all__ = ["LayerLaw", "longest_wall_face", "String", "WedgeLayers", "build_strings", "build_wedges"]
