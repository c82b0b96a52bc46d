"""The paper's Fig. 6: does the fin build-up matter next to the unsteady terms?"""

from dataclasses import replace

import numpy as np

from bayeslat.paper import experiments as paper
from bayeslat.aero.indicial import unsteady_forms
from bayeslat.plots.responses import plot_yaw_rate_responses

B, L, Q = paper.FIG6_LABELS


def test_fig6_ratio_and_what_drives_it():
    """Measured on our reconstruction and asserted as measured.

    With Eq. 4's constants from a one-term Wagner reduction (y = 0.5, z = 0.1054: a rate
    2 z u / c_v = 10.6 1/s, three times the Dutch-roll frequency) the build-up shifts
    the Dutch-roll peak: for the aileron input it changes |r/da| by ~0.37 of what the
    unsteady terms change (the paper's finding holds), for the rudder input by ~3 times
    (it does not). A faster build-up (larger z) restores the finding for both: the ratio
    falls like 1/z.
    """
    resp = paper.fig6_responses()
    ratio = resp.change(B, L) / resp.change(L, Q)
    assert ratio[1] < 0.5          # aileron: build-up far smaller than the unsteady terms
    assert ratio[0] > 1.0          # rudder: not so with the Wagner-based rate
    forms = unsteady_forms("navion-sweep30")
    ratios = []
    for z in (0.1054, 0.3, 1.0, 3.0):
        faster = replace(forms, fin_buildup=replace(forms.fin_buildup, z=z))
        r = paper.fig6_responses(forms=faster)
        ratios.append(r.change(B, L) / r.change(L, Q))
    ratios = np.array(ratios)
    assert np.all(np.diff(ratios, axis=0) < 0)          # monotone in the build-up rate
    assert np.all(ratios[-1] < 0.1)                      # fast build-up: negligible
    fig = plot_yaw_rate_responses(resp)
    assert len(fig.axes) == 2
