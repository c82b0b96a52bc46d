"""Run the study bayeslat.paper.studies.notebooks, as ``bayeslat study notebooks`` does.

Usage: ``python studies/notebooks.py -o DIR [--fast] [--force]``
"""

from bayeslat.paper.runner import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("notebooks"))
