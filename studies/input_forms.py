"""Run the study bayeslat.paper.studies.input_forms, as ``bayeslat study input_forms`` does.

Usage: ``python studies/input_forms.py -o DIR [--fast] [--force]``
"""

from bayeslat.paper.runner import script_main

if __name__ == "__main__":
    raise SystemExit(script_main("input_forms"))
