"""Run the study bayeslat.paper.studies.posteriors, as ``bayeslat study posteriors`` does.

Usage: ``python studies/posteriors.py -o DIR [--fast] [--force]``
"""

from bayeslat.paper.runner import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("posteriors"))
