"""What the paper's Table 1 implies about its lags: Eq. 1-3 scales fitted to cases II/III.

The scales (:mod:`bayeslat.paper.inverse`): how much faster the aileron vortex system's
lags run (Eqs. 2, 3), how large the sideslip sidewash transient is (Eq. 1) and what
fraction of the aileron sidewash lags, each 1 for our physics. Least squares over them of
our noise-free case II/III estimates against the paper's, in units of the paper's bounds
(a small grid, then least squares). Held out: the paper's Table 3 case II/III % changes,
recomputed with the fitted scales.
"""

from __future__ import annotations

from bayeslat.aero.indicial import unsteady_forms
from bayeslat.paper import inverse
from bayeslat.paper import published
from bayeslat.paper.studies import kit
from bayeslat.plots.inverse import plot_seed_misfit

MEANING = {"time": "aileron vortex lags (Eqs. 2, 3) run this many times faster",
           "beta_transient": "sideslip sidewash transient (Eq. 1) times this",
           "lagging": "fraction of the aileron sidewash that lags (Eq. 2)"}


def sizes(fast: bool) -> dict:
    """The grid of (time, beta_transient) tried first and the evaluation budget (at full
    size the least squares converges well within it: about 5 steps of 4 evaluations)."""
    if fast:
        return {"grid": {"time": (1.0, 4.0), "beta_transient": (1.0, 5.0)}, "evaluations": 10}
    return {"grid": {"time": (1.0, 2.0, 4.0, 8.0), "beta_transient": (1.0, 3.0, 6.0)},
            "evaluations": 44}


def run(out_dir, fast: bool = False) -> dict:
    """The fitted scales, the misfits, the Table 3 check, a table and a figure."""
    st = kit.Study("table1_inverse", "What lag the paper's Table 1 implies (Eq. 1-3 scales "
                   "fitted to cases II/III)", out_dir, fast)
    s = kit.settings(fast)
    size = sizes(fast)
    st.setting(aircraft=s.aircraft, duration_s=s.duration, band_rad_s=s.band, noise="0 %",
               grid=size["grid"], evaluations=size["evaluations"],
               optimiser="grid, then least squares (trust region, forward-difference "
                         "Jacobian) in log(time), beta_transient, lagging")
    with st.timer("search"):
        found = inverse.fit_scales(s, size["grid"], size["evaluations"],
                                   evaluate=lambda sc: _estimates(s, sc))
    physical = found["evaluated"].get(inverse.PHYSICAL)      # the grid holds (1, 1, 1)
    if physical is None:
        with st.timer("physical estimates"):
            physical = _estimates(s, inverse.PHYSICAL)
    fitted, scales = found["estimates"], found["scales"]
    m_phys, m_fit = inverse.misfit(physical), found["misfit"]
    z = {"physical scales": inverse.seed_z(physical), "fitted scales": inverse.seed_z(fitted)}
    with st.timer("Table 3 check"):
        second = kit.clean(s, inverse.TABLE3_FORMS[1])
        changes = {"physical": inverse.table3_changes(s, inverse.PHYSICAL, first=physical,
                                                      second_data=second),
                   "fitted": inverse.table3_changes(s, scales, first=fitted)}
    agree = {k: inverse.table3_agreement(v) for k, v in changes.items()}
    forms = unsteady_forms(s.aircraft)
    delay = inverse.effective_delay(forms.sidewash_aileron)
    delay_fit = inverse.effective_delay(inverse.lag_forms(forms, *scales).sidewash_aileron)

    st.table("scales", "The Eq. 1-3 scales: our physics and the best fit to the paper's Table 1 "
             "cases II/III", ["scale", "physical", "fitted", "meaning"],
             [[n, p, f, MEANING[n]] for n, p, f in zip(inverse.SCALE_NAMES, inverse.PHYSICAL,
                                                       scales)]
             + [["Eq. 2 effective delay (s)", delay, delay_fit,
                 "int (1 - d_sigma2/ss) dt of the aileron sidewash"],
                ["misfit", m_phys, m_fit, "sum over II/III, 14 derivatives, of squared bounds"]],
             formats={"physical": ".4g", "fitted": ".4g"}, text_columns=("scale", "meaning"),
             note=f"{len(found['history'])} evaluations (noise-free case I data, case II fit, "
                  "case III by the Eq. 18 offsets).")
    rows = []
    for n in inverse.NAMES:
        row = [n]
        for c in ("II", "III"):
            seed, bound = inverse.SEED[c][n]
            row += [seed, bound, physical[c][n], z["physical scales"][c][n], fitted[c][n],
                    z["fitted scales"][c][n]]
        rows.append(row)
    cols = ["parameter"] + [f"{x} {c}" for c in ("II", "III")
                            for x in ("paper", "paper CRB", "ours physical", "z physical",
                                      "ours fitted", "z fitted")]
    st.table("fit", "Cases II/III: the paper's estimates, ours with the physical and the fitted "
             "scales (z = (ours - paper) / paper's bound)", cols, rows,
             formats={c: (".1f" if c.startswith("z") else ".4f") for c in cols[1:]},
             text_columns=("parameter",),
             note="0 % noise: our estimates are the equivalent-derivative limit; the paper's "
                  "noise level for cases II/III is not stated.")
    rows = [[n] + [v for c in ("II", "III") for v in (published.TABLE3[c][n],
                                                      changes["physical"][c][n],
                                                      changes["fitted"][c][n])]
            for n in published.TABLE3["II"]]
    t3cols = ["parameter"] + [f"{x} {c} %" for c in ("II", "III")
                              for x in ("paper", "ours physical", "ours fitted")]
    st.table("table3_check", "Held out: the paper's Table 3 case II/III % changes between input "
             "forms, ours with the physical and the fitted scales", t3cols, rows,
             formats={c: ".1f" for c in t3cols[1:]}, text_columns=("parameter",),
             note="Ours: noise-free, inputs 'paper' vs '3211' (the paper's two forms are not "
                  "known); the fit did not use these numbers.")
    st.figure("misfit", plot_seed_misfit(z, found["history"]),
              "(ours - paper) / paper's bound for cases II and III at the physical and the "
              "fitted scales (symmetric-log axis), and the misfit over the search.")

    improved = m_fit < 0.5 * m_phys
    st.finding("Table 1", "scales fitted to Table 1 reduce the misfit at least 2-fold",
               improved, f"misfit {m_phys:.4g} -> {m_fit:.4g}")
    better3 = (agree["fitted"]["median_log10_ratio"] < agree["physical"]["median_log10_ratio"])
    st.finding("Table 3", "the fitted scales bring Table 3's case II/III % changes nearer the "
               "paper's (held out)", better3, _agree_text(agree))
    verdict_text = _verdict(scales, m_phys, m_fit, delay, delay_fit, z, agree, improved,
                            better3)
    st.record(misfit_physical=m_phys, misfit_fitted=m_fit,
              scales=dict(zip(inverse.SCALE_NAMES, scales)),
              physical_scales=dict(zip(inverse.SCALE_NAMES, inverse.PHYSICAL)),
              evaluations=len(found["history"]), eq2_effective_delay_s=[delay, delay_fit],
              table3_agreement=agree, verdict=verdict_text)
    st.text(verdict_text)
    worst = sum(v**2 for c in z["fitted scales"].values() for v in c.values())
    share = worst / (2 * len(inverse.NAMES))
    st.statement("Table 1", "agrees" if share <= 4 else ("partly agrees" if improved
                                                          else "differs"), verdict_text)
    return st.finish()


def _estimates(s, scales) -> dict:
    """inverse.estimates_at; at the physical scales on the studies' shared clean maneuver."""
    data = kit.clean(s) if tuple(scales) == inverse.PHYSICAL else None
    return inverse.estimates_at(s, scales, data=data)


def _agree_text(agree: dict) -> str:
    return "; ".join(f"{k}: {a['within_factor_2']} of {a['pairs']} within a factor 2, median "
                     f"|log10 ratio| {a['median_log10_ratio']:.2f}, rank correlation "
                     f"{a['rank_correlation']:+.2f}" for k, a in agree.items())


def _verdict(scales, m_phys, m_fit, delay, delay_fit, z, agree, improved, better3) -> str:
    time, beta, lagging = scales
    big = sorted(((abs(v), f"{n} ({c})") for c, d in z["fitted scales"].items()
                  for n, v in d.items()), reverse=True)[:3]
    if not improved:
        return (f"No scales of Eqs. 1-3 bring our cases II/III near the paper's (misfit "
                f"{m_phys:.4g} at the physical scales, {m_fit:.4g} at the best, time x{time:.2f}, "
                f"Eq. 1 transient x{beta:.2f}, lagging fraction {lagging:.2f}): the paper's "
                "Table 1 biases are not a matter of the lags' time scales or sizes on our "
                "reconstruction.")
    pattern = agree["fitted"]["rank_correlation"] > 0
    held = ("and the held-out Table 3 changes move nearer the paper's too (" if better3 and pattern
            else "and the held-out Table 3 changes move nearer the paper's in size but not in "
            "pattern (their rank correlation with the paper's stays negative; " if better3 else
            "but the held-out Table 3 changes do not move nearer the paper's (")
    wake = 0.5 * delay / delay_fit          # wake speed / u that would give the fitted delay
    reading = (f"a delay of {delay_fit:.3f} s would need the aileron wake to travel at "
               f"{wake:.1f} u (the starting vortex moves at u/2), faster than the free "
               "stream: not a physical wake, so the paper's case I data probably carried "
               "the aileron vortex effect at nearly its steady value (its Eq. 2 time scale "
               "read in other units, or the lag left out of part of the computation) rather "
               "than the lag its stated geometry gives" if wake > 1 else
               f"a delay of {delay_fit:.3f} s corresponds to the aileron wake travelling at "
               f"{wake:.2f} u (the starting vortex moves at u/2), within physical reach: the "
               "paper's geometry gave a shorter lag than our reconstruction of it")
    return (f"The paper's Table 1 cases II/III are reproduced best (misfit {m_phys:.4g} -> "
            f"{m_fit:.4g} squared bounds over 28 numbers) when the aileron vortex lags run "
            f"{time:.2f} x faster than our Eq. 2/3 fits of its geometry give, with "
            f"{100 * lagging:.0f} % of the aileron sidewash lagging (effective delay "
            f"{delay_fit:.3f} s against our {delay:.3f} s) and the Eq. 1 sideslip transient "
            f"x{beta:.2f}; {held}{_agree_text(agree)}). What it implies about the paper's own "
            f"computation: {reading}. Furthest from the paper at the fitted scales, in bounds: "
            f"{', '.join(b for _, b in big)}.")
