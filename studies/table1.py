"""Run the study bayeslat.paper.studies.table1, as ``bayeslat study table1`` does.

Usage: ``python studies/table1.py -o DIR [--fast] [--force]``
"""

from bayeslat.paper.runner import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("table1"))
