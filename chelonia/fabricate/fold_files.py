"""The fold model's files in a design folder: one binary STL per part under fold/ (mm, body frame)
and fold.png, the picture of the folded robot."""

from __future__ import annotations

import numpy as np

from chelonia.model.spec import CrawlerDesign
from chelonia.fabricate.fold_model import fold_model
from chelonia.fabricate.fold_picture import fold_png
from hardware.horns import HornSet, stl_bytes
from learning.sim.morphology import Morphology

PNG_FILE = "fold.png"


def fold_files(d: CrawlerDesign, horns: HornSet, morphology: Morphology) -> dict[str, bytes]:
    model = fold_model(d, horns, np.asarray(morphology.fin_frame, dtype=float).T)
    files = {f"fold/{p.name}.stl": stl_bytes(p.mesh) for p in model.parts}
    files[PNG_FILE] = fold_png(model, f"chelonia {d.tag}: folded, joints at 0")
    return files
