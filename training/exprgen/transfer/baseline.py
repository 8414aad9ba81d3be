"""The geometric baseline at work: one GeometricRetargeter per character, calibrated as the manifest says
(`geometric-baseline`: the human neutral and spread that `exprgen train all` measured on fer2013-train)."""

from pathlib import Path

import numpy as np

from exprgen_core.errors import UserError
from exprgen.geometry.retarget import GeometricRetargeter
from exprgen.geometry.space import GeometrySpace


def geometric_baseline(manifest: dict, models_dir: Path) -> dict[str, GeometricRetargeter]:
    """Character name -> its retargeter, for every character of the manifest."""
    entry = next((n for n in manifest.get("networks", []) if n["name"] == "geometric-baseline"), None)
    if entry is None:
        raise UserError(f"{models_dir}/manifest.json has no `geometric-baseline` calibration; run "
                        "`exprgen train all` (it exports it)")
    human = GeometrySpace(np.array(entry["humanNeutral"]), np.array(entry["humanScale"]))
    return {character["name"]: GeometricRetargeter.for_character(character, human, models_dir)
            for character in manifest["characters"]}
