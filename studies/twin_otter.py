"""Run the study bayeslat.paper.studies.twin_otter, as ``bayeslat study twin_otter`` does.

Usage: ``python studies/twin_otter.py -o DIR [--fast] [--force]``
"""

from bayeslat.paper.runner import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("twin_otter"))
