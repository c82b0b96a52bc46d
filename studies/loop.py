"""Run the study bayeslat.paper.studies.loop, as ``bayeslat study loop`` does.

Usage: ``python studies/loop.py -o DIR [--fast] [--force]``
"""

from bayeslat.paper.runner import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("loop"))
