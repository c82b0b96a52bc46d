"""The paper's Table 3: % change of the estimates between two input forms, 5 % noise, per case.

Each form's estimate is the mean over three noise seeds (as paper.table3), so the change
measures the systematic dependence on the input rather than one noise draw; the noise
floor column says how much of a change three seeds cannot resolve.
"""

from __future__ import annotations

import math

import numpy as np

from bayeslat.paper.studies import kit
from bayeslat.paper import experiments as paper
from bayeslat.paper import published

FORMS = ("paper", "3211")
NOISE = 0.05
PAPER_NAMES = tuple(published.TABLE3["I"])


def run(out_dir, fast: bool = False) -> dict:
    """Table 3 beside the paper, with the noise floor of our case I changes."""
    st = kit.Study("table3", "Sensitivity of the estimates to the input form (the paper's Table 3)",
                   out_dir, fast)
    s = kit.settings(fast)
    st.setting(aircraft=s.aircraft, forms=" vs ".join(FORMS), noise="5 %",
               duration_s=s.duration, estimate="mean over the noise seeds")
    st.seed(noise_seeds=list(kit.TABLE3_SEEDS))
    fits = {}
    for form in FORMS:
        with st.timer(f"simulate {form}"):
            kit.clean(s, form)
        with st.timer("fits"):
            for case in paper.CASES:
                fits[form, case] = [kit.case_fit(s, case, NOISE, seed, form).result
                                    for seed in kit.TABLE3_SEEDS]
    names = fits[FORMS[0], "I"][0].names[:fits[FORMS[0], "I"][0].n_model]
    mean = {k: {n: float(np.mean([r.value(n) for r in runs])) for n in names}
            for k, runs in fits.items()}
    floor_sd = {k: {n: float(np.mean([r.bound(n) for r in runs])) / math.sqrt(len(runs))
                    for n in names} for k, runs in fits.items()}
    a, b = FORMS
    change = {c: {n: 100 * abs(mean[b, c][n] - mean[a, c][n]) / max(abs(mean[a, c][n]), 1e-12)
                  for n in names} for c in paper.CASES}
    floor = {n: 100 * math.hypot(floor_sd[a, "I"][n], floor_sd[b, "I"][n])
             / max(abs(mean[a, "I"][n]), 1e-12) for n in names}

    rows = [[n, published.TABLE3["I"][n], change["I"][n], floor[n],
             published.TABLE3["II"][n], change["II"][n],
             published.TABLE3["III"][n], change["III"][n]] for n in PAPER_NAMES]
    pct = {c: ".2f" for c in ("paper I %", "ours I %", "ours I noise floor %", "paper II %",
                              "ours II %", "paper III %", "ours III %")}
    st.table("table3", f"Table 3 (Lambda = 30 deg, 5 % noise): % change of the estimates, "
             f"input '{a}' vs '{b}'", ["parameter", "paper I %", "ours I %",
                                       "ours I noise floor %", "paper II %", "ours II %",
                                       "paper III %", "ours III %"], rows, formats=pct,
             note="Noise floor: 1 sd of the change that noise alone leaves in a mean over "
                  f"{len(kit.TABLE3_SEEDS)} seeds (mean CRB / sqrt(seeds), both forms). The "
                  "paper does not say which two input forms it compared.",
             text_columns=("parameter",))
    others = [n for n in names if n not in PAPER_NAMES]
    st.table("table3_other", "The other derivatives (not in the paper's Table 3)",
             ["parameter", "ours I %", "ours I noise floor %", "ours II %", "ours III %"],
             [[n, change["I"][n], floor[n], change["II"][n], change["III"][n]] for n in others],
             formats={c: ".2f" for c in ("ours I %", "ours I noise floor %", "ours II %",
                                         "ours III %")},
             note="A % change is relative to the first form's estimate: for a derivative "
                  "whose true value is 0 (Cyda) the case I figure is relative to a "
                  "near-zero estimate and says little.", text_columns=("parameter",))

    least = {n: change["I"][n] < min(change["II"][n], change["III"][n]) for n in PAPER_NAMES}
    for n in PAPER_NAMES:
        st.finding("Table 3", f"case I changes least between input forms ({n})", least[n],
                   f"I {change['I'][n]:.2f} %, II {change['II'][n]:.2f} %, "
                   f"III {change['III'][n]:.2f} %")
    in_noise = [n for n in PAPER_NAMES if change["I"][n] <= 3 * floor[n]]
    st.finding("Table 3", "our case I changes are within 3 noise floors (noise, not the input)",
               len(in_noise) == len(PAPER_NAMES),
               f"{len(in_noise)} of {len(PAPER_NAMES)} derivatives")
    worst = {c: max(PAPER_NAMES, key=lambda n: change[c][n]) for c in paper.CASES}
    paper_worst = {c: max(PAPER_NAMES, key=lambda n: published.TABLE3[c][n]) for c in paper.CASES}
    verdict = "agrees" if all(least.values()) else (
        "partly agrees" if sum(least.values()) >= len(least) / 2 else "differs")
    st.statement(
        "Table 3", verdict,
        f"Case I changes least for {sum(least.values())} of {len(least)} derivatives (paper: "
        f"all); our largest case I change is {change['I'][worst['I']]:.2f} % ({worst['I']}; "
        f"paper <= {max(published.TABLE3['I'].values()):.2f} %), "
        + ("all within 3 noise floors of three 5 %-noise seeds, so what remains is noise"
           if len(in_noise) == len(PAPER_NAMES) else
           f"{len(in_noise)} of {len(PAPER_NAMES)} within 3 noise floors")
        + f". Cases II/III: up to {change['II'][worst['II']]:.0f} % ({worst['II']}) and "
        f"{change['III'][worst['III']]:.0f} % ({worst['III']}); the paper's largest are "
        f"{published.TABLE3['II'][paper_worst['II']]:.1f} % and "
        f"{published.TABLE3['III'][paper_worst['III']]:.1f} % ({paper_worst['III']}). Sizes "
        "differ because the case II/III biases differ (Table 1: our aileron-sidewash lag; a "
        "% change is large where the estimate is near zero: the paper's case II Cnp is "
        f"{published.TABLE1_CASE2['Cnp'][0]:+.4f}, ours {mean[a, 'II']['Cnp']:+.4f}) and "
        f"because the paper's two input forms are not known (ours: '{a}' and '{b}').")
    return st.finish()
