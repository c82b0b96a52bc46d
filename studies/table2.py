"""Run the study bayeslat.paper.studies.table2, as ``bayeslat study table2`` does.

Usage: ``python studies/table2.py -o DIR [--fast] [--force]``
"""

from bayeslat.paper.runner import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("table2"))
