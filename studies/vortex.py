"""Run the study bayeslat.paper.studies.vortex, as ``bayeslat study vortex`` does.

Usage: ``python studies/vortex.py -o DIR [--fast] [--force]``
"""

from bayeslat.paper.runner import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("vortex"))
