"""Generic laminate geometry on shapely: materials and stack, the Laminate algebra, fabrication
features, sheets and passes, DXF/SVG export and manufacturability checks."""

from laminate.geometry import ROUND, BufferStyle, Laminate
from laminate.materials import Material, Stack, five_layer

__all__ = ["ROUND", "BufferStyle", "Laminate", "Material", "Stack", "five_layer"]
