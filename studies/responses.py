"""Run the study bayeslat.paper.studies.responses, as ``bayeslat study responses`` does.

Usage: ``python studies/responses.py -o DIR [--fast] [--force]``
"""

from bayeslat.paper.runner import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("responses"))
