"""Run the study bayeslat.paper.studies.fig7, as ``bayeslat study fig7`` does.

Usage: ``python studies/fig7.py -o DIR [--fast] [--force]``
"""

from bayeslat.paper.runner import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("fig7"))
