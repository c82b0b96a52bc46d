"""Run the study bayeslat.paper.studies.tail_weight, as ``bayeslat study tail_weight`` does.

Usage: ``python studies/tail_weight.py -o DIR [--fast] [--force]``
"""

from bayeslat.paper.runner import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("tail_weight"))
