"""The NASA Twin Otter lateral-directional maneuvers of SIDPAC v2.0 (Klein & Morelli).

The folder holds ``totter_f1_017_data.mat`` (rudder 2-1-1 then aileron doublet, the
estimation maneuver), ``totter_f1_014_data.mat`` (rudder and aileron doublets, the
validation maneuver), ``reference.json`` (SIDPAC's published estimates and Cramer-Rao
bounds) and ``README.md`` (channels, units, flight condition). Read the ``.mat`` files with
:func:`bayeslat.data.sidpac.load_twin_otter`.
"""

from __future__ import annotations

import os
from importlib.resources import files
from pathlib import Path

#: environment variable naming a folder that holds ``twin-otter/`` (overrides the shipped copy)
DATA_ENV = "BAYESLAT_DATA"


def data_folder() -> Path:
    """The folder of the Twin Otter files: ``$BAYESLAT_DATA/twin-otter`` when the
    environment variable is set, else the copy installed with the package."""
    root = os.environ.get(DATA_ENV)
    if root:
        return Path(root) / "twin-otter"
    return Path(str(files(__name__)))
