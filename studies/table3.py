"""Run the study bayeslat.paper.studies.table3, as ``bayeslat study table3`` does.

Usage: ``python studies/table3.py -o DIR [--fast] [--force]``
"""

from bayeslat.paper.runner import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("table3"))
