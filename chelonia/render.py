"""`chelonia.render`: rendering a design to its files, by the name it has always had (chelonia.fabricate.render)."""

from chelonia.fabricate.render import Rendered, render, render_files

__all__ = ["Rendered", "render", "render_files"]
