"""The package's one vocabulary: channel names, model cases, noise and boundary forms.

Every module and the command line take these names from here (the CLI builds its
choices from these tuples), so a name is spelled once.

Conventions: stability axes, x forward, y right, z down, small perturbations about level
trim. States x = [beta, p, r, phi] (rad, rad/s, rad/s, rad); inputs u = [dr, da] (rad;
positive da = left aileron trailing edge down, giving a positive rolling moment, so
Clda > 0); outputs z = [beta, p, r, phi, ay] with ay in g.
"""

#: states of the lateral equations of motion
STATE_NAMES = ("beta", "p", "r", "phi")
#: control inputs: rudder, aileron
INPUT_NAMES = ("dr", "da")
#: measured outputs: the four states and the lateral acceleration (in g)
OUTPUT_NAMES = ("beta", "p", "r", "phi", "ay")
#: units of the outputs, as used in parameter names of output effects
OUTPUT_UNITS = {"beta": "rad", "p": "rad_s", "r": "rad_s", "phi": "rad", "ay": "g"}

#: stability and control derivatives, in canonical order (rates non-dimensionalised
#: with b/(2U))
DERIVATIVE_NAMES = (
    "Cyb", "Cyp", "Cyr", "Cydr", "Cyda",
    "Clb", "Clp", "Clr", "Cldr", "Clda",
    "Cnb", "Cnp", "Cnr", "Cndr", "Cnda",
)

#: model cases: I = every unsteady term, II = time lags omitted, III = quasi-steady
CASES = ("I", "II", "III")
#: forms of the lateral-acceleration output
AY_FORMS = ("side_force", "kinematic")
#: forms of the output-noise spectral matrix S
NOISE_FORMS = ("diagonal", "full", "sidpac")
#: treatments of a record's boundary term x(T) e^{-j w T} - x(0)
BOUNDARY_FORMS = ("auto", "none", "delta", "ends")
#: noise treatments of the posterior
POSTERIOR_NOISE = ("plugin", "marginal")
#: the sampler's moves: an independence proposal from the MLE's t approximation mixed
#: with differential evolution, differential evolution alone, emcee's stretch move
SAMPLER_MOVES = ("independence", "de", "stretch")
#: the moves ``sample`` uses unless told otherwise
DEFAULT_MOVES = "independence"
#: steps per walker of a posterior run unless told otherwise, per moves: after a fifth
#: is burnt, at least 50 autocorrelation times (what a reliable tau needs) of a
#: near-Gaussian posterior, where tau is ~3 steps with the independence proposal and
#: 40-80 with DE
DEFAULT_STEPS = {"independence": 1000, "de": 5000, "stretch": 5000}

#: unmeasured disturbance inputs of the process-noise model: atmospheric gusts enter the
#: aerodynamic sideslip, roll rate or yaw rate (the vane reads beta + beta_gust; gyros
#: read inertial rates); process noise enters the roll or yaw equation as an angular
#: acceleration (rad/s^2)
DISTURBANCES = ("beta_gust", "p_gust", "r_gust", "p_process", "r_process")
#: when the likelihood models turbulence: by evidence, always, never
PROCESS_NOISE_MODES = ("auto", "on", "off")
