"""The paper's Fig. 7: measured (simulated case I, 5 % noise) vs the responses of the case II and
III estimates, simulated in the time domain on the measured inputs.

The paper's finding: cases II and III still match the measured responses well although
several of their parameters are far from the truth. Measured here as the residual RMS
of each output against the noise (the residual of a perfect model).
"""

from __future__ import annotations

import numpy as np

from bayeslat.paper.studies import kit
from bayeslat.paper import experiments as paper
from bayeslat.paper import published
from bayeslat.names import OUTPUT_NAMES
from bayeslat.plots.responses import plot_time_responses

NOISE = 0.05
SHOWN_S = 20.0            # the maneuver and its settling; the rest of the record is trim
GOOD = 2.0                # "matches well": residual RMS within 2x the noise's


def run(out_dir, fast: bool = False) -> dict:
    """Fig. 7 and the residual table."""
    st = kit.Study("fig7", "Measured vs estimated responses (the paper's Fig. 7)", out_dir, fast)
    s = kit.settings(fast)
    st.setting(aircraft=s.aircraft, noise="5 %", duration_s=s.duration, input=s.input,
               shown=f"first {SHOWN_S:g} s", criterion=f"residual RMS <= {GOOD} x the noise's")
    st.seed(noise=kit.NOISE_SEED)
    with st.timer("fits"):
        fits = [f for f in kit.table1_fits(s) if f.noise == NOISE]
    data = kit.noisy(s, NOISE, kit.NOISE_SEED)
    with st.timer("simulate estimates"):
        hist = paper.fig7_responses(data, fits, s, cases=("II", "III"))
    shown = hist["t"] <= SHOWN_S
    plot = {"t": hist["t"][shown], "measured": hist["measured"][shown],
            "II": hist["II"][shown], "III": hist["III"][shown]}
    st.figure("fig7", plot_time_responses(plot),
              f"The paper's Fig. 7: measured (case I simulation, 5 % noise) and the responses of "
              f"the case II and III estimates on the same inputs, first {SHOWN_S:g} s.")
    clean = kit.clean(s).outputs
    # the noise itself (measured - noise-free truth): the residual of a perfect model
    rms = {"I": np.sqrt(np.mean((hist["measured"] - clean) ** 2, axis=0))}
    for case in ("II", "III"):
        rms[case] = np.sqrt(np.mean((hist["measured"] - hist[case]) ** 2, axis=0))
    signal = np.sqrt(np.mean(clean ** 2, axis=0))
    rows = [[o, 100 * rms["I"][i] / signal[i], 100 * rms["II"][i] / signal[i],
             100 * rms["III"][i] / signal[i], rms["II"][i] / rms["I"][i],
             rms["III"][i] / rms["I"][i]] for i, o in enumerate(OUTPUT_NAMES)]
    st.table("fig7_residuals", "Time-domain residual RMS, % of each output's RMS (whole record)",
             ["output", "noise %", "case II %", "case III %", "II / noise", "III / noise"],
             rows, formats={"noise %": ".2f", "case II %": ".2f", "case III %": ".2f",
                            "II / noise": ".2f", "III / noise": ".2f"},
             note="noise: measured minus the noise-free truth, the residual of a perfect "
                  "model (5 % of each output's RMS). The paper prints no numbers for Fig. 7.",
             text_columns=("output",))
    ratio = np.maximum(rms["II"], rms["III"]) / rms["I"]
    good = ratio <= GOOD
    for i, o in enumerate(OUTPUT_NAMES):
        st.finding("Fig. 7", f"cases II/III match the measured {o} (residual <= {GOOD} x the noise)",
                   bool(good[i]), f"worst of II/III: {ratio[i]:.2f} x the noise")
    worst = OUTPUT_NAMES[int(np.argmax(ratio))]
    est3 = next(f for f in fits if f.case == "III").estimates()
    truth = paper.truth(s)
    st.statement(
        "Fig. 7", kit.verdict_from(good),
        f"Cases II and III fit the measured responses with residuals of "
        f"{min(rows, key=lambda r: r[2])[2]:.1f}-{max(max(r[2], r[3]) for r in rows):.1f} % of the "
        f"output RMS against the noise's "
        f"{min(r[1] for r in rows):.1f}-{max(r[1] for r in rows):.1f} %; worst {worst}, "
        f"{ratio.max():.2f} x the noise. "
        + ("So, as in the paper, the responses match well although Table 1 shows several "
           "parameters far from the truth: the biased parameters absorb the unsteady terms."
           if good.all() else
           f"The match is good in {', '.join(o for o, g in zip(OUTPUT_NAMES, good) if g)}; "
           f"not in {', '.join(o for o, g in zip(OUTPUT_NAMES, good) if not g)}"
           + (f": the case II/III Cyda (case III {est3['Cyda']:+.3f}, true "
              f"{truth['Cyda']:+.3f}) feeds the aileron straight into a_y, which shows as "
              "spikes at the aileron's corners; the lagged aileron sidewash it stands in for "
              "builds up instead. The paper's Cyda estimates are much smaller "
              f"({published.TABLE1_CASE2['Cyda'][0]:+.4f}, "
              f"{published.TABLE1_CASE3['Cyda'][0]:+.4f}, Table 1)."
              if not good[OUTPUT_NAMES.index("ay")] else ".")))
    return st.finish()
