"""Input-form sensitivity seen in the posteriors: cases I, II, III estimated on the same
airplane from two input forms (5 % noise), their posteriors overlaid per case with the
Bhattacharyya overlap, and the MLE % change (the measure of the paper's Table 3) beside.

The Bayesian counterpart of the paper's Table 3: case I's posteriors from different inputs
should overlap (the model is right), cases II/III should move.
"""

from __future__ import annotations

from bayeslat.paper.studies import kit
from bayeslat.paper import experiments as paper
from bayeslat.paper import published
from bayeslat.inference.compare import overlap
from bayeslat.plots.posterior import input_form_overlay

FORMS = ("paper", "3211")
NAMES = tuple(published.TABLE3["I"])


def run(out_dir, fast: bool = False) -> dict:
    """Posterior overlays, overlaps and the MLE Table 3 beside them."""
    st = kit.Study("input_forms", "Input-form sensitivity of the posteriors", out_dir, fast)
    s = kit.settings(fast)
    st.setting(aircraft=s.aircraft, forms=" vs ".join(FORMS), noise="5 %",
               duration_s=s.duration, overlap="Bhattacharyya coefficient of the 1-D "
               "posteriors (1 identical, 0 disjoint)",
               sampler={form: {"I": kit.sampler(fast, "crosscheck"),
                               "II, III": kit.sampler(fast, "shift")} for form in FORMS})
    st.seed(noise=kit.NOISE_SEED, sampler=kit.SAMPLER_SEED)
    runs = {}
    for form in reversed(FORMS):       # the second form first: the first is shared
        with st.timer(f"simulate {form}"):
            kit.clean(s, form)
        with st.timer(f"sample {form}"):
            runs[form] = kit.posteriors(s, form, fast)
    a, b = FORMS
    chains = {f"{form} {c}": runs[form][c][1] for form in FORMS for c in paper.CASES}
    st.convergence("convergence", "Sampler convergence (emcee), per input form and case",
                   chains, label="input, case")
    # the paper's nine derivatives only: every number below reads these
    ov = {c: {n: overlap(runs[a][c][1].samples(n), runs[b][c][1].samples(n)) for n in NAMES}
          for c in paper.CASES}
    mle_change = {c: {n: 100 * abs(runs[b][c][0].value(n) - runs[a][c][0].value(n))
                      / max(abs(runs[a][c][0].value(n)), 1e-12) for n in NAMES}
                  for c in paper.CASES}
    rows = [[n] + [ov[c][n] for c in paper.CASES] + [mle_change[c][n] for c in paper.CASES]
            + [published.TABLE3[c][n] for c in paper.CASES] for n in NAMES]
    st.table("overlap", f"Posterior overlap between inputs '{a}' and '{b}', with the MLE % "
             "change and the paper's Table 3",
             ["parameter", "overlap I", "overlap II", "overlap III", "MLE change I %",
              "MLE change II %", "MLE change III %", "paper I %", "paper II %", "paper III %"],
             rows, formats={**{f"overlap {c}": ".3f" for c in paper.CASES},
                            **{f"MLE change {c} %": ".2f" for c in paper.CASES},
                            **{f"paper {c} %": ".2f" for c in paper.CASES}},
             note="MLE change: one noise seed per form (the posteriors' data); the Table 3 "
                  "study averages three.", text_columns=("parameter",))
    st.figure("overlay", input_form_overlay({c: {form: runs[form][c][1] for form in FORMS}
                                             for c in paper.CASES}, names=NAMES),
              f"Posteriors from the '{a}' and '{b}' inputs, per case (columns) and "
              "derivative (rows); titles give the overlap.")
    mean_ov = {c: sum(ov[c][n] for n in NAMES) / len(NAMES) for c in paper.CASES}
    st.finding("input forms", "case I posteriors from the two inputs overlap (mean overlap "
               "> 0.5)", mean_ov["I"] > 0.5,
               ", ".join(f"mean overlap {c} {mean_ov[c]:.2f}" for c in paper.CASES),
               requires={f"{form} I": runs[form]["I"][1] for form in FORMS})
    for n in NAMES:
        st.finding("input forms", f"{n}: case I overlaps more than cases II and III",
                   ov["I"][n] > max(ov["II"][n], ov["III"][n]),
                   ", ".join(f"{c} {ov[c][n]:.2f}" for c in paper.CASES), requires=chains)
    moved = [n for n in NAMES if max(ov["II"][n], ov["III"][n]) < 0.1]
    st.text(f"Mean overlap over the paper's nine derivatives: case I {mean_ov['I']:.2f}, "
            f"case II {mean_ov['II']:.2f}, case III {mean_ov['III']:.2f}. Cases II/III "
            f"posteriors move apart (overlap < 0.1) for {', '.join(moved) or 'none'}: the "
            "quasi-steady models absorb the unsteady terms differently for each input.")
    return st.finish()
