"""Sampling a posterior with emcee, and the convergence report of the chain.

:func:`sample` runs ``emcee.EnsembleSampler(vectorize=True)`` from the MLE plus a Gaussian
ball of the MLE's covariance (CRB-sized marginals). One ``numpy.random.SeedSequence(seed)``
seeds both the ball and emcee's generator, so the same seed gives a bitwise-identical
chain. The run is a sequence of chunks of at most ``checkpoint_every`` steps, each stored
in the optional :class:`~bayeslat.inference.checkpoint.Checkpoint`; the convergence
(integrated autocorrelation time, chain length in autocorrelation times, ESS, acceptance)
is reported in the result, never silently.

Moves: by default (``moves="independence"``) 70 % of the steps propose for every walker a
fresh draw from a multivariate t around the MLE with the MLE's covariance (the
posterior's Gaussian approximation, the same one the starting ball is drawn from), the
other 30 % are differential-evolution moves. Where the posterior is near that
approximation (a unimodal posterior of a well-identified fit) the draws are nearly
independent: on the case I posterior of the paper's simulated record the autocorrelation
time is ~3 steps against ~40-70 for DE alone, some 20 times more effective samples per
log-posterior evaluation. Where it is not, the DE moves still mix the ensemble, and the
convergence report shows a low acceptance and a long tau. ``moves="de"`` is DE alone.

Thinning: ``thin="auto"`` keeps every k-th step after the burn-in with
k = max(1, floor(min_i tau_i / 2)), tau_i the integrated autocorrelation time of
parameter i on the unthinned kept chain: at least two draws per autocorrelation time of
the fastest-mixing parameter, so every parameter keeps nearly all its effective samples
while the stored draws shrink by k. The result's settings record ``thin`` (the k used) and
``thin_rule``.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import emcee
import numpy as np
from tqdm import tqdm

from bayeslat.errors import ModelError
from bayeslat.inference.arviz_io import bulk_ess
from bayeslat.inference.checkpoint import Checkpoint, StopRequest, run_identity
from bayeslat.inference.posterior import Posterior, PosteriorResult
from bayeslat.names import DEFAULT_MOVES, DEFAULT_STEPS, SAMPLER_MOVES

#: chains shorter than this many integrated autocorrelation times are flagged: below
#: about 50 tau the estimate of tau itself is unreliable (emcee's autocorrelation guide)
MIN_TAU_MULTIPLE = 50.0
#: bulk ESS below this is flagged (Vehtari et al. 2021 recommend >= 400)
MIN_ESS = 400.0
#: a mean acceptance fraction below this means the moves barely move
MIN_MEAN_ACCEPTANCE = 0.1
#: a walker accepting less than this is stuck
MIN_WALKER_ACCEPTANCE = 0.02
#: steps between checkpoint writes by default (an interrupted run loses at most these)
CHECKPOINT_EVERY = 100
#: the rule of ``thin="auto"`` (module docstring), as the settings record it
AUTO_THIN_RULE = "max(1, floor(min tau / 2)), tau per parameter on the unthinned kept chain"

#: degrees of freedom of the independence proposal's multivariate t
INDEPENDENCE_DOF = 10.0
#: share of the steps the independence proposal takes in ``moves="independence"``
INDEPENDENCE_SHARE = 0.7


def _de_mixture():
    # emcee's suggested differential-evolution mixture. On the 14-parameter case-III
    # posterior it gave tau ~ 50 steps against ~ 120 for the stretch move.
    return [(emcee.moves.DEMove(), 0.8), (emcee.moves.DESnookerMove(), 0.2)]


def _moves(name: str, posterior: Posterior):
    if name == "de":
        return _de_mixture()
    if name == "stretch":
        return None
    mean, cov = gaussian_approximation(posterior)
    rest = 1.0 - INDEPENDENCE_SHARE
    return [(independence_move(mean, cov), INDEPENDENCE_SHARE)] + \
        [(move, rest * weight) for move, weight in _de_mixture()]


def independence_move(mean: np.ndarray, cov: np.ndarray,
                      dof: float = INDEPENDENCE_DOF) -> emcee.moves.MHMove:
    """A Metropolis-Hastings independence proposal: a multivariate t around ``mean``.

    Every walker proposes a fresh draw x' from t_dof(mean, cov) whatever its position x,
    accepted with probability min(1, p(x') q(x) / (p(x) q(x'))), q the t density. Where
    the posterior is near its Gaussian approximation the draws are nearly independent
    (tau of a few steps); the t's tails keep p/q bounded for any posterior whose tails are
    no heavier, which makes the chain uniformly ergodic (Mengersen and Tweedie 1996), and a
    posterior far from the approximation shows as a low acceptance and a long tau in the
    convergence report.

    Raises
    ------
    ModelError
        If ``cov`` is not positive definite.
    """
    mean = np.asarray(mean, float)
    try:
        factor = np.linalg.cholesky(np.asarray(cov, float))
    except np.linalg.LinAlgError as exc:
        raise ModelError("the MLE's covariance is not positive definite: the independence "
                         "proposal needs one (use moves='de'; on the command line "
                         "--moves de)") from exc
    d, dof = mean.size, float(dof)

    def log_q(x):
        z = np.linalg.solve(factor, (x - mean).T)
        return -0.5 * (dof + d) * np.log1p(np.sum(z * z, axis=0) / dof)

    def propose(coords, random):
        k = coords.shape[0]
        z = random.standard_normal((k, d)) / np.sqrt(random.chisquare(dof, k) / dof)[:, None]
        new = mean + z @ factor.T
        return new, log_q(coords) - log_q(new)

    return emcee.moves.MHMove(propose)


def default_walkers(n: int) -> int:
    """4 walkers per parameter, at least 32 (even)."""
    w = max(32, 4 * n)
    return w + (w % 2)


def sample(posterior: Posterior, *, walkers: int | None = None, steps: int | None = None,
           burn: int | None = None, thin: int | str = 1, seed: int = 0,
           moves: str = DEFAULT_MOVES, init_scale: float = 1.0, progress: bool = False,
           backend_path: str | Path | None = None, resume: bool = False,
           force: bool = False, checkpoint_every: int = CHECKPOINT_EVERY) -> PosteriorResult:
    """Sample a posterior with emcee and report convergence.

    Parameters
    ----------
    posterior : Posterior
        The log posterior (its ``log_prob`` is called with batches of walkers).
    walkers : int, optional
        Ensemble size; default :func:`default_walkers` (4 per parameter, at least 32).
    steps : int, optional
        Total steps per walker, burn-in included; default ``DEFAULT_STEPS[moves]`` (1000
        for ``"independence"``, 5000 for the others: 50 autocorrelation times or more of
        a near-Gaussian posterior after the burn-in).
    burn : int, optional
        Steps discarded at the start; default a fifth of ``steps``.
    thin : int or "auto"
        Keep every ``thin``-th step after the burn-in; ``"auto"``: the rule of the module
        docstring (``AUTO_THIN_RULE``).
    seed : int
        Seeds both the starting ball and emcee's generator (through the supported
        ``emcee.State(random_state=...)``): the same seed gives a bitwise-identical chain.
    moves : {"independence", "de", "stretch"}
        ``"independence"`` (default, ``DEFAULT_MOVES``): 70 % of the steps an
        independence proposal from a multivariate t (10 degrees of freedom) around the
        MLE with its covariance (:func:`independence_move`), 30 % the DE mixture. On
        near-Gaussian posteriors (the paper's simulated records at 5 % noise) it accepts
        ~60 % and gives tau ~3 steps, against 40-80 for ``"de"``; a posterior far from
        the MLE's Gaussian approximation still mixes through the DE share, and shows as
        a low acceptance and a long tau. ``"de"``: 80 % DEMove + 20 % DESnookerMove,
        ~2.5x shorter autocorrelation than the stretch move on these posteriors, and no
        use of the MLE's covariance beyond the starting ball; ``"stretch"``: emcee's
        default affine-invariant stretch move.
    init_scale : float
        The starting ball is N(MLE, init_scale^2 * MLE covariance), clipped into the prior
        (parameters without a bound get 1e-4 of their prior width).
    progress : bool
        Show a tqdm progress bar (on stderr), counting resumed steps as done.
    backend_path : str or Path, optional
        Checkpoint: an emcee HDF5 backend file (``emcee.backends.HDFBackend``, group
        ``mcmc``) that receives the chain every ``checkpoint_every`` steps, with the
        generator state after the last stored step. It is created atomically and kept
        after the run (it is the whole chain). An existing file is refused unless
        ``resume`` or ``force``.
    resume : bool
        Continue the run stored at ``backend_path``: the chain goes on from its last stored
        step with the generator state stored with it, so the final chain is bitwise the
        one an uninterrupted run with the same seed gives. The checkpoint must belong to
        the same run (walkers, parameters, seed, moves, model, band, noise and the same
        starting ball to 1e-9); ``steps`` may grow, not shrink. A checkpoint that is
        already complete is read, not rerun. Without a checkpoint file the run starts
        from the beginning.
    force : bool
        Replace an existing checkpoint instead of refusing it (``resume`` takes
        precedence).
    checkpoint_every : int
        Steps between checkpoint writes: a run that is killed loses at most this many
        (a Ctrl-C loses none). The chain does not depend on it.

    Returns
    -------
    PosteriorResult

    Raises
    ------
    ModelError
        On bad sampler settings, or ``steps`` fewer than a checkpoint already holds.
    OutputExistsError
        If ``backend_path`` exists and neither ``resume`` nor ``force`` is given.
    DataError
        If the checkpoint to resume is unreadable or belongs to another run.
    KeyboardInterrupt
        On Ctrl-C: the step under way is finished and stored in the checkpoint first (a
        second Ctrl-C interrupts at once, losing at most the steps since the last
        checkpoint write); the message says how far the run got.

    Notes
    -----
    A run is a sequence of ``emcee.EnsembleSampler.sample`` calls of at most
    ``checkpoint_every`` steps, each continuing from the :class:`emcee.State` (walker
    positions, log posterior, generator state) the previous one ended with; that state
    is what the checkpoint stores, so a resumed run makes the same draws.
    """
    n = posterior.n
    if moves not in SAMPLER_MOVES:
        raise ModelError(f"unknown moves '{moves}'; expected one of "
                         f"{', '.join(SAMPLER_MOVES)}")
    walkers = default_walkers(n) if walkers is None else int(walkers)
    auto_thin = thin == "auto"
    steps = DEFAULT_STEPS[moves] if steps is None else int(steps)
    burn = steps // 5 if burn is None else int(burn)
    thin = 1 if auto_thin else int(thin)
    checkpoint_every = int(checkpoint_every)
    _check_settings(n, walkers, steps, burn, thin, checkpoint_every)
    seeds = np.random.SeedSequence(seed).spawn(2)
    start = _starting_ball(posterior, walkers, init_scale, np.random.default_rng(seeds[0]))
    emcee_random = np.random.RandomState(np.random.MT19937(seeds[1]))
    state = emcee.State(start, random_state=emcee_random.get_state())
    checkpoint, done = None, 0
    if backend_path is not None:
        identity = run_identity(posterior.describe(), walkers, seed, moves, init_scale)
        checkpoint = Checkpoint.attach(backend_path, identity, start, resume=resume,
                                       force=force)
        done = checkpoint.iteration
        if done > steps:
            raise ModelError(f"{checkpoint.path}: the checkpoint holds {done} steps, more "
                             f"than steps = {steps}; ask for at least {done} steps")
        if done:
            state = checkpoint.last_state()
    resumed_at = done
    sampler = emcee.EnsembleSampler(walkers, n, posterior.log_prob, vectorize=True,
                                    moves=_moves(moves, posterior))
    t0 = time.perf_counter()
    _run_chunks(sampler, state, done, steps, checkpoint_every, checkpoint, progress)
    elapsed = time.perf_counter() - t0
    if checkpoint is not None:
        full, full_log_prob, accepted, start = checkpoint.read()
    else:
        full, full_log_prob = sampler.get_chain(), sampler.get_log_prob()
        accepted = sampler.backend.accepted
    moved = np.any(np.diff(np.concatenate([start[None], full]), axis=0) != 0, axis=-1)
    kept = slice(burn + thin - 1, steps, thin)                     # emcee's own slicing
    with np.errstate(invalid="ignore", divide="ignore"):
        # a walker that never moved has a 0/0 autocorrelation: tau NaN, reported below
        tau = thin * np.asarray(emcee.autocorr.integrated_time(full[kept], tol=0), float)
    if auto_thin:
        thin = automatic_thin(tau, steps - burn)
        kept = slice(burn + thin - 1, steps, thin)
    chain = full[kept]
    log_prob = full_log_prob[kept]
    acceptance = accepted / steps
    settings = {"sampler": "emcee", "emcee_version": emcee.__version__, "moves": moves,
                "walkers": walkers, "steps": steps, "burn": burn, "thin": thin,
                "thin_rule": AUTO_THIN_RULE if auto_thin else "given",
                "seed": int(seed), "init_scale": float(init_scale),
                "backend_path": None if backend_path is None else str(backend_path),
                "checkpoint_every": checkpoint_every, "resumed_at_step": resumed_at}
    report = _convergence(posterior, chain, tau, steps - burn, acceptance, burn, moves)
    return PosteriorResult(posterior=posterior, names=posterior.names, chain=chain,
                           log_prob=log_prob, accepted=moved[kept],
                           acceptance_fraction=acceptance,
                           autocorr_time=tau, settings=settings, elapsed_s=elapsed, **report)


def automatic_thin(tau: np.ndarray, kept_steps: int) -> int:
    """The thinning of ``thin="auto"``: max(1, floor(min tau / 2)) over the finite
    autocorrelation times, at most ``kept_steps``."""
    finite = tau[np.isfinite(tau) & (tau > 0)]
    if not finite.size:
        return 1
    return int(min(max(1, math.floor(float(finite.min()) / 2)), kept_steps))


def _check_settings(n: int, walkers: int, steps: int, burn: int, thin: int,
                    checkpoint_every: int) -> None:
    if walkers < 2 * n or walkers % 2:
        raise ModelError(f"walkers = {walkers}: emcee needs an even number >= 2 * n = {2 * n}")
    if thin < 1 or burn < 0 or steps - burn < thin:
        raise ModelError(f"steps = {steps}, burn = {burn}, thin = {thin}: need thin >= 1, "
                         "burn >= 0 and at least one kept step after the burn-in")
    if checkpoint_every < 1:
        raise ModelError(f"checkpoint_every = {checkpoint_every}: need at least 1 step")


def _run_chunks(sampler: emcee.EnsembleSampler, state: emcee.State, done: int, steps: int,
                every: int, checkpoint: Checkpoint | None, progress: bool) -> None:
    """Advance ``sampler`` from ``state`` (after ``done`` steps) to ``steps`` in chunks.

    Each chunk of at most ``every`` steps continues from the state the previous one ended
    with and is appended to ``checkpoint`` with the generator state after it. A first
    Ctrl-C ends the chunk after the step under way, stores it and raises
    :class:`KeyboardInterrupt` saying how far the run got.
    """
    accepted = np.zeros(sampler.nwalkers)
    with tqdm(total=steps, initial=done, disable=not progress, file=sys.stderr,
              desc="emcee", unit="step") as bar, StopRequest() as stop:
        while done < steps and not stop.requested:
            taken = 0
            for state in sampler.sample(state, iterations=min(every, steps - done)):
                taken += 1
                bar.update(1)
                if stop.requested:
                    break
            total = sampler.backend.accepted
            if checkpoint is not None and taken:
                checkpoint.append(sampler.get_chain()[-taken:], sampler.get_log_prob()[-taken:],
                                  total - accepted, state.random_state)
            accepted = total.copy()
            done += taken
    if stop.requested:
        where = ("" if checkpoint is None else
                 f"; {checkpoint.path} holds them: rerun with --resume to continue")
        raise KeyboardInterrupt(f"sampling interrupted after {done} of {steps} steps{where}")


def gaussian_approximation(posterior: Posterior, scale: float = 1.0):
    """The MLE and its covariance (times ``scale^2``): the posterior's Gaussian
    approximation. Parameters without a bound get variance (1e-4 prior width)^2."""
    fr = posterior.fit_result
    width = posterior.upper - posterior.lower
    known = np.isfinite(fr.bounds) & (fr.bounds > 0)
    cov = np.diag(np.where(known, 0.0, (1e-4 * width) ** 2))
    idx = np.flatnonzero(known)
    target = fr.information.get("recommended_covariance", fr.covariance)
    cov[np.ix_(idx, idx)] = np.asarray(target)[np.ix_(idx, idx)] * scale ** 2
    return np.asarray(fr.values, float), cov


def _starting_ball(posterior: Posterior, walkers: int, scale: float,
                   rng: np.random.Generator) -> np.ndarray:
    mean, cov = gaussian_approximation(posterior, scale)
    start = rng.multivariate_normal(mean, cov, size=walkers, method="eigh")
    margin = 1e-9 * (posterior.upper - posterior.lower)
    return np.clip(start, posterior.lower + margin, posterior.upper - margin)


def _convergence(posterior, chain, tau, n_steps, acceptance, burn, moves) -> dict:
    names = posterior.names
    walkers = chain.shape[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        n_over_tau = n_steps / tau
        ess_tau = n_steps * walkers / tau
    ess = bulk_ess(names, chain)
    problems: list[str] = []
    for name, t, r in zip(names, tau, n_over_tau):
        if not np.isfinite(t) or t <= 0:
            problems.append(f"{name}: autocorrelation time could not be estimated "
                            f"(tau = {t}); the chain does not move in this parameter")
        elif r < MIN_TAU_MULTIPLE:
            problems.append(_tau_message(name, t, r, n_steps))
    for name, e in zip(names, ess):
        if not e >= MIN_ESS:
            problems.append(_ess_message(name, e))
    finite_tau = tau[np.isfinite(tau)]
    if finite_tau.size and burn < 2 * finite_tau.max():
        problems.append(f"burn-in of {burn} steps is less than 2 autocorrelation times "
                        f"(tau max {finite_tau.max():.1f} steps of "
                        f"{names[int(np.nanargmax(tau))]})")
    acc_mean, acc_min = float(np.mean(acceptance)), float(np.min(acceptance))
    if acc_mean < MIN_MEAN_ACCEPTANCE:
        why = ("the posterior is far from the MLE's Gaussian approximation that the "
               "independence proposal draws from; moves='de' (--moves de) does not use it"
               if moves == "independence" else "the proposals are too bold for this posterior")
        problems.append(f"mean acceptance fraction {acc_mean:.3f} < {MIN_MEAN_ACCEPTANCE}: "
                        f"{why}")
    if acc_min < MIN_WALKER_ACCEPTANCE:
        problems.append(f"walker {int(np.argmin(acceptance))} accepted only {acc_min:.3f} "
                        f"of its proposals (< {MIN_WALKER_ACCEPTANCE}): a stuck walker")
    notes = _prior_truncation(posterior, chain)
    return {"n_over_tau": n_over_tau, "ess": ess, "ess_tau": ess_tau,
            "converged": not problems, "warnings": tuple(problems + notes)}


def _tau_message(name: str, tau: float, n_over_tau: float, n_steps: int) -> str:
    return (f"{name}: chain of {n_steps} kept steps is only {n_over_tau:.1f} "
            f"autocorrelation times (tau = {tau:.1f} steps); need >= "
            f"{MIN_TAU_MULTIPLE:g} tau = {math.ceil(MIN_TAU_MULTIPLE * tau)} "
            "steps, and tau itself is unreliable below that")


def _ess_message(name: str, ess: float) -> str:
    return f"{name}: bulk ESS {ess:.0f} < {MIN_ESS:g}"


@dataclass(frozen=True)
class ShortChain:
    """The parameters a chain is too short for, in one piece of advice.

    ``names`` are the parameters with a finite autocorrelation time below
    ``MIN_TAU_MULTIPLE`` kept steps per tau, or a finite bulk ESS below ``MIN_ESS``;
    ``kept_needed`` the kept steps that meet both criteria for every parameter, taking
    tau as estimated (50 times the largest) and the ESS as growing in proportion to the
    chain; ``warnings`` the per-parameter lines of these problems, as they stand in the
    result's warnings; ``summary`` one line that says it all but the remedy.
    """

    names: tuple[str, ...]
    kept_needed: int
    warnings: tuple[str, ...]
    summary: str


def short_chain(result: PosteriorResult) -> ShortChain | None:
    """What makes ``result``'s chain too short, or None when its length is enough."""
    n_steps = result.settings["steps"] - result.settings["burn"]
    tau, ratio, ess = result.autocorr_time, result.n_over_tau, result.ess
    short_tau = [i for i, t in enumerate(tau) if np.isfinite(t) and t > 0
                 and ratio[i] < MIN_TAU_MULTIPLE]
    low_ess = [i for i, e in enumerate(ess) if np.isfinite(e) and e < MIN_ESS]
    if not short_tau and not low_ess:
        return None
    names = result.names
    lines = tuple([_tau_message(names[i], tau[i], ratio[i], n_steps) for i in short_tau]
                  + [_ess_message(names[i], ess[i]) for i in low_ess])
    finite_tau = tau[np.isfinite(tau) & (tau > 0)]
    needed = [math.ceil(MIN_TAU_MULTIPLE * float(finite_tau.max()))] if short_tau else []
    if low_ess:
        needed.append(math.ceil(n_steps * MIN_ESS / float(min(ess[i] for i in low_ess))))
    parts = []
    if short_tau:
        r = ratio[short_tau]
        parts.append(f"N/tau {r.min():.1f}-{r.max():.1f} < {MIN_TAU_MULTIPLE:g}")
    if low_ess:
        e = ess[low_ess]
        parts.append(f"bulk ESS {e.min():.0f}-{e.max():.0f} < {MIN_ESS:g}")
    flagged = tuple(names[i] for i in sorted(set(short_tau) | set(low_ess)))
    summary = (f"chain of {n_steps} kept steps too short for {len(flagged)} of "
               f"{len(names)} parameters ({'; '.join(parts)})")
    return ShortChain(flagged, max(needed), lines, summary)


def _prior_truncation(posterior, chain) -> list[str]:
    """Flag posteriors pressed against a prior bound (they are then not the likelihood's)."""
    flat = chain.reshape(-1, chain.shape[-1])
    edge = 0.001 * (posterior.upper - posterior.lower)
    out = []
    for i, name in enumerate(posterior.names):
        near = np.mean((flat[:, i] < posterior.lower[i] + edge[i])
                       | (flat[:, i] > posterior.upper[i] - edge[i]))
        if near > 0.01:
            out.append(f"{name}: {100 * near:.1f} % of the draws lie at a prior bound "
                       f"({posterior.lower[i]:g}, {posterior.upper[i]:g}); the prior "
                       "truncates the posterior")
    return out
