"""Stretched (Navier-Stokes) layers of the Frontal Delaunay Method: strings, layer law, wedges."""

from ._builder import WedgeLayers, build_wedges
from ._law import LayerLaw
from ._strings import String, build_strings

__all__ = ["LayerLaw", "String", "WedgeLayers", "build_strings", "build_wedges"]
