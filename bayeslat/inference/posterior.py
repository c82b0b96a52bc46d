"""Bayesian posteriors of the lateral model with emcee, stored as arviz InferenceData.

The posterior uses the same :class:`~bayeslat.inference.likelihood.Likelihood` object as the MLE
(spec section 7): nothing of the model or of the Whittle likelihood is re-implemented
here. Parameters are all of the likelihood's (the model's free parameters followed by the
boundary nuisance parameters).

Priors (explicit, bounded, independent uniform):

* model parameters: uniform within the model's parameter bounds
  (``model.parameter_set.bounds``, +/- 5 per rad for the derivatives); a side that is
  infinite there is replaced by ``MLE -/+ nuisance_width * CRB``;
* nuisance parameters: uniform in ``MLE +/- nuisance_width * CRB`` (default 50 CRB:
  wide enough never to touch a posterior that is within a few CRB of the MLE, narrow
  enough to be a proper prior);
* ``prior_bounds={name: (lower, upper)}`` overrides any of them.

Noise: ``"plugin"`` (default) holds S at the MLE's noise covariance; ``"marginal"``
integrates a diagonal S out with a Jeffreys prior (see :class:`Posterior`).

Sampling: :func:`sample` runs ``emcee.EnsembleSampler(vectorize=True)`` from the MLE plus a
Gaussian ball of the MLE's covariance (CRB-sized marginals), seeded so that the same seed
gives a bitwise-identical chain, and reports convergence (integrated autocorrelation time,
chain length in autocorrelation times, ESS, acceptance) in the result, never silently.

arviz: only what its 0.23 and 1.x lines share is used (``ess``, ``loo``,
``from_netcdf``, ``to_netcdf``, dimensions selected by name). The InferenceData is built
from xarray Datasets whose dimensions are named here; :func:`_assemble` is the one place
that knows that arviz 0.x holds them in ``InferenceData`` and 1.x in ``xarray.DataTree``.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import threading
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import emcee
import h5py
import numpy as np
import xarray as xr
from scipy import stats
from tqdm import tqdm

from bayeslat.atomic import atomic_write, check_writable
from bayeslat.errors import DataError, ModelError, OutputExistsError
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import FitResult
from bayeslat.names import INPUT_NAMES, OUTPUT_NAMES

with warnings.catch_warnings():
    # arviz 0.23 announces its 1.0 refactor on import; nothing for a user to act on.
    warnings.simplefilter("ignore", FutureWarning)
    import arviz as az

NOISE_TREATMENTS = ("plugin", "marginal")

#: chains shorter than this many integrated autocorrelation times are flagged (spec 7)
MIN_TAU_MULTIPLE = 50.0
#: bulk ESS below this is flagged (Vehtari et al. 2021 recommend >= 400)
MIN_ESS = 400.0
#: a mean acceptance fraction below this means the moves barely move
MIN_MEAN_ACCEPTANCE = 0.1
#: a walker accepting less than this is stuck
MIN_WALKER_ACCEPTANCE = 0.02
#: cross-check tolerances where the posterior is near Gaussian (spec 7)
CROSSCHECK_SHIFT = 0.2
CROSSCHECK_SD_RATIO = (0.8, 1.25)
#: the log-likelihood per frequency is evaluated this many draws at a time
_CHUNK = 2048
#: steps between checkpoint writes by default (an interrupted run loses at most these)
CHECKPOINT_EVERY = 100


# ----------------------------------------------------------------------------- posterior
class Posterior:
    """Log posterior over all of a likelihood's parameters (see the module docstring).

    Parameters
    ----------
    likelihood : Likelihood
        The likelihood the MLE maximised (model + frequency-domain data).
    fit_result : FitResult
        Its MLE: the centre of the starting ball, the CRBs that size the nuisance priors,
        and (``noise="plugin"``) the noise covariance.
    noise : {"plugin", "marginal"}
        ``"plugin"`` (default): S fixed at ``fit_result.noise_covariance`` and
        ``ln p = sum_k [-v_k^H S^-1 v_k - ln det(pi S)]``, the per-frequency Whittle sum.
        It is the default because it is exactly the likelihood whose curvature gives the
        Cramer-Rao bounds, so the cross-check posterior vs CRB isolates what the spec asks
        (non-Gaussianity of the posterior), it works for full as well as diagonal S, and
        with m of 50 or more frequencies the uncertainty of S widens the posterior only
        by O(1/m). ``"marginal"``: a diagonal S integrated out with a Jeffreys prior,
        ``ln p = -m sum_i ln sum_k |v_ik|^2`` (``likelihood.marginal_loglike``); use it
        when few frequencies make S itself uncertain or the MLE's S is suspect. Requires
        a likelihood with ``noise="diagonal"``.
    prior_bounds : dict of {str: (float, float)}, optional
        Uniform-prior bounds that replace the defaults for the named parameters.
    nuisance_width : float
        Half-width of the default nuisance priors (and of model priors whose model bound
        is infinite) in CRBs of the MLE.

    Raises
    ------
    ModelError
        If ``fit_result`` belongs to other parameters, a default prior needs a CRB that
        the MLE could not give, a bound is not finite and ordered, or the MLE lies
        outside the prior.
    """

    def __init__(self, likelihood: Likelihood, fit_result: FitResult, *, noise: str = "plugin",
                 prior_bounds: dict[str, tuple[float, float]] | None = None,
                 nuisance_width: float = 50.0):
        if noise not in NOISE_TREATMENTS:
            raise ModelError(f"unknown noise treatment '{noise}'; expected one of "
                             f"{', '.join(NOISE_TREATMENTS)}")
        if tuple(fit_result.names) != tuple(likelihood.names):
            raise ModelError(f"the fit's parameters ({', '.join(fit_result.names)}) are not "
                             f"the likelihood's ({', '.join(likelihood.names)})")
        if noise == "marginal" and likelihood.noise != "diagonal":
            raise ModelError("noise='marginal' integrates out a diagonal S; the likelihood "
                             f"has noise='{likelihood.noise}' (use noise='plugin')")
        self.likelihood, self.fit_result, self.noise = likelihood, fit_result, noise
        self.names: tuple[str, ...] = tuple(likelihood.names)
        self.noise_covariance = np.asarray(fit_result.noise_covariance)
        self.lower, self.upper, self.prior_source = self._prior(
            prior_bounds or {}, float(nuisance_width))
        self._log_volume = float(np.sum(np.log(self.upper - self.lower)))

    def _prior(self, overrides, width):
        L, fr = self.likelihood, self.fit_result
        unknown = set(overrides) - set(self.names)
        if unknown:
            raise ModelError(f"prior_bounds name(s) {sorted(unknown)} are not parameters; "
                             f"parameters are {', '.join(self.names)}")
        lo_m, hi_m = L.model.parameter_set.bounds
        lo = np.concatenate([lo_m, np.full(len(L.nuisance_names), -np.inf)])
        hi = np.concatenate([hi_m, np.full(len(L.nuisance_names), np.inf)])
        source = ["model bounds" if i < L.n_model else "" for i in range(self.n)]
        for i, name in enumerate(self.names):
            if name in overrides:
                lo[i], hi[i] = (float(b) for b in overrides[name])
                source[i] = "prior_bounds"
                continue
            if np.isfinite(lo[i]) and np.isfinite(hi[i]):
                continue
            crb = fr.crb[i]
            if not (np.isfinite(crb) and crb > 0):
                raise ModelError(f"{name}: the MLE gives no Cramer-Rao bound to size its "
                                 f"default prior (MLE +/- {width:g} CRB); give "
                                 "prior_bounds={'" + name + "': (lower, upper)}")
            if not np.isfinite(lo[i]):
                lo[i] = fr.values[i] - width * crb
            if not np.isfinite(hi[i]):
                hi[i] = fr.values[i] + width * crb
            source[i] = f"MLE +/- {width:g} CRB" if source[i] == "" else \
                f"model bounds, infinite side at MLE +/- {width:g} CRB"
        for i, name in enumerate(self.names):
            if not (np.isfinite(lo[i]) and np.isfinite(hi[i]) and lo[i] < hi[i]):
                raise ModelError(f"{name}: prior bounds ({lo[i]:g}, {hi[i]:g}) must be "
                                 "finite with lower < upper")
            if not lo[i] <= fr.values[i] <= hi[i]:
                raise ModelError(f"{name}: the MLE {fr.values[i]:g} lies outside its prior "
                                 f"({lo[i]:g}, {hi[i]:g})")
        return lo, hi, tuple(source)

    @property
    def n(self) -> int:
        """Number of parameters."""
        return len(self.names)

    @property
    def m(self) -> int:
        """Number of frequencies (data points for LOO)."""
        return self.likelihood.data.m

    def _batch(self, theta) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        if theta.shape[-1] != self.n:
            raise ModelError(f"theta has {theta.shape[-1]} entries; expected {self.n} "
                             f"({', '.join(self.names)})")
        return theta.reshape(-1, self.n)

    def in_prior(self, theta: np.ndarray) -> np.ndarray:
        """Whether each row of ``theta`` (nb, n) lies inside the prior: ``(nb,)`` bool."""
        batch = self._batch(theta)
        return np.all((batch >= self.lower) & (batch <= self.upper), axis=1)

    def log_prior(self, theta: np.ndarray) -> np.ndarray:
        """Normalised log density of the uniform prior: ``(nb,)``, -inf outside."""
        return np.where(self.in_prior(theta), -self._log_volume, -np.inf)

    def log_likelihood(self, theta: np.ndarray) -> np.ndarray:
        """The likelihood's log-likelihood for a batch ``(nb, n)``: ``(nb,)``."""
        batch = self._batch(theta)
        if self.noise == "plugin":
            return self.likelihood.loglike(batch, self.noise_covariance)
        return self.likelihood.marginal_loglike(batch)

    def log_likelihood_per_frequency(self, theta: np.ndarray) -> np.ndarray:
        """Pointwise log-likelihood per frequency for LOO: ``(nb, m)``.

        ``"plugin"``: the Whittle terms ``-v_k^H S^-1 v_k - ln det(pi S)`` at the MLE's S
        (they sum to :meth:`log_likelihood`). ``"marginal"``: the same terms with S at its
        estimate given theta, ``S_hat(theta) = diag(sum_k |v_k|^2)/m``; they sum to the
        marginal log-likelihood plus a constant, the same for every model on these data,
        so LOO rankings are unaffected.
        """
        batch = self._batch(theta)
        L = self.likelihood
        if self.noise == "plugin":
            return L.per_frequency_loglike(batch, self.noise_covariance)
        v = L.residuals(batch)                                        # (nb, m, 5)
        s_hat = np.real(np.diagonal(L.noise_covariance(v), axis1=-2, axis2=-1))
        return -np.sum(np.abs(v) ** 2 / s_hat[:, None, :] + np.log(math.pi * s_hat)[:, None, :],
                       axis=-1)

    def log_prob(self, theta: np.ndarray) -> np.ndarray:
        """Log posterior (unnormalised) for a batch ``(nb, n)``: ``(nb,)``, -inf outside.

        Vectorised over the batch (emcee's ``vectorize=True``); the likelihood is only
        evaluated for rows inside the prior, and a non-finite likelihood counts as -inf.
        """
        batch = self._batch(theta)
        out = self.log_prior(batch)
        inside = np.isfinite(out)
        if inside.any():
            with np.errstate(all="ignore"):
                ll = self.log_likelihood(batch[inside])
            out[inside] += np.where(np.isfinite(ll), ll, -np.inf)
        return out

    def describe(self) -> dict:
        """Model case, aircraft, band and the prior: the metadata a posterior file keeps."""
        L = self.likelihood
        return {"model": L.model.case, "aircraft": L.model.aircraft.name,
                "band_rad_s": [float(b) for b in L.data.band], "n_frequencies": int(self.m),
                "source": str(L.data.source), "boundary": L.boundary, "noise": self.noise,
                "noise_form": L.noise, "parameters": list(self.names),
                "prior": "independent uniform",
                "prior_lower": self.lower.tolist(), "prior_upper": self.upper.tolist(),
                "prior_source": list(self.prior_source)}


# ----------------------------------------------------------------------------- sampling
@dataclass(frozen=True, eq=False)
class PosteriorResult:
    """Posterior draws and their convergence report.

    ``chain`` is ``(draws, walkers, n)`` after discarding ``burn`` steps and thinning;
    ``log_prob`` and ``accepted`` (whether that step's proposal was accepted) are
    ``(draws, walkers)``. ``autocorr_time`` is in steps of the unthinned chain,
    ``n_over_tau`` the kept chain length (steps) in autocorrelation times, ``ess`` arviz's
    bulk ESS (walkers as chains; emcee's walkers are not independent, so read it with
    ``ess_tau = steps_kept * walkers / tau``). ``converged`` is False whenever
    ``warnings`` holds a convergence problem.
    """

    posterior: Posterior
    names: tuple[str, ...]
    chain: np.ndarray
    log_prob: np.ndarray
    accepted: np.ndarray
    acceptance_fraction: np.ndarray
    autocorr_time: np.ndarray
    n_over_tau: np.ndarray
    ess: np.ndarray
    ess_tau: np.ndarray
    converged: bool
    warnings: tuple[str, ...]
    settings: dict = field(default_factory=dict)
    elapsed_s: float = float("nan")

    @property
    def flat(self) -> np.ndarray:
        """All kept draws ``(draws * walkers, n)``."""
        return self.chain.reshape(-1, self.chain.shape[-1])

    def samples(self, name: str) -> np.ndarray:
        """The kept draws of one parameter, flattened."""
        if name not in self.names:
            raise ModelError(f"no parameter '{name}'; parameters are {', '.join(self.names)}")
        return self.chain[..., self.names.index(name)].ravel()

    @property
    def mean(self) -> np.ndarray:
        """Posterior mean per parameter."""
        return self.flat.mean(axis=0)

    @property
    def sd(self) -> np.ndarray:
        """Posterior standard deviation per parameter."""
        return self.flat.std(axis=0, ddof=1)


MOVES = ("de", "stretch")


def _moves(name: str):
    if name == "de":
        # emcee's suggested differential-evolution mixture. On the 14-parameter case-III
        # posterior it gave tau ~ 50 steps against ~ 120 for the stretch move.
        return [(emcee.moves.DEMove(), 0.8), (emcee.moves.DESnookerMove(), 0.2)]
    if name == "stretch":
        return None
    raise ModelError(f"unknown moves '{name}'; expected one of {', '.join(MOVES)}")


def default_walkers(n: int) -> int:
    """4 walkers per parameter, at least 32 (even)."""
    w = max(32, 4 * n)
    return w + (w % 2)


def sample(posterior: Posterior, *, walkers: int | None = None, steps: int = 5000,
           burn: int = 1000, thin: int = 1, seed: int = 0, moves: str = "de",
           init_scale: float = 1.0, progress: bool = False,
           backend_path: str | Path | None = None, resume: bool = False,
           force: bool = False, checkpoint_every: int = CHECKPOINT_EVERY) -> PosteriorResult:
    """Sample a posterior with emcee and report convergence.

    Parameters
    ----------
    posterior : Posterior
        The log posterior (its ``log_prob`` is called with batches of walkers).
    walkers : int, optional
        Ensemble size; default :func:`default_walkers` (4 per parameter, at least 32).
    steps : int
        Total steps per walker, burn-in included.
    burn : int
        Steps discarded at the start.
    thin : int
        Keep every ``thin``-th step after the burn-in.
    seed : int
        Seeds both the starting ball and emcee's generator (through the supported
        ``emcee.State(random_state=...)``): the same seed gives a bitwise-identical chain.
    moves : {"de", "stretch"}
        ``"de"`` (default): 80 % DEMove + 20 % DESnookerMove, ~2.5x shorter
        autocorrelation than the stretch move on these posteriors; ``"stretch"``:
        emcee's default affine-invariant stretch move.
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
    walkers = default_walkers(n) if walkers is None else int(walkers)
    steps, burn, thin = int(steps), int(burn), int(thin)
    if walkers < 2 * n or walkers % 2:
        raise ModelError(f"walkers = {walkers}: emcee needs an even number >= 2 * n = {2 * n}")
    if thin < 1 or burn < 0 or steps - burn < thin:
        raise ModelError(f"steps = {steps}, burn = {burn}, thin = {thin}: need thin >= 1, "
                         "burn >= 0 and at least one kept step after the burn-in")
    checkpoint_every = int(checkpoint_every)
    if checkpoint_every < 1:
        raise ModelError(f"checkpoint_every = {checkpoint_every}: need at least 1 step")
    seeds = np.random.SeedSequence(seed).spawn(2)
    start = _starting_ball(posterior, walkers, init_scale, np.random.default_rng(seeds[0]))
    emcee_random = np.random.RandomState(np.random.MT19937(seeds[1]))
    state = emcee.State(start, random_state=emcee_random.get_state())
    checkpoint, done = None, 0
    if backend_path is not None:
        identity = _run_identity(posterior, walkers, seed, moves, init_scale)
        checkpoint = _Checkpoint.attach(backend_path, identity, start, resume=resume,
                                        force=force)
        done = checkpoint.iteration
        if done > steps:
            raise ModelError(f"{checkpoint.path}: the checkpoint holds {done} steps, more "
                             f"than steps = {steps}; ask for at least {done} steps")
        if done:
            state = checkpoint.last_state()
    resumed_at = done
    sampler = emcee.EnsembleSampler(walkers, n, posterior.log_prob, vectorize=True,
                                    moves=_moves(moves))
    accepted = np.zeros(walkers)
    t0 = time.perf_counter()
    with tqdm(total=steps, initial=done, disable=not progress, file=sys.stderr,
              desc="emcee", unit="step") as bar, _StopRequest() as stop:
        while done < steps and not stop.requested:
            taken = 0
            for state in sampler.sample(state, iterations=min(checkpoint_every, steps - done)):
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
    elapsed = time.perf_counter() - t0
    if checkpoint is not None:
        full, full_log_prob, accepted, start = checkpoint.read()
    else:
        full, full_log_prob = sampler.get_chain(), sampler.get_log_prob()
    moved = np.any(np.diff(np.concatenate([start[None], full]), axis=0) != 0, axis=-1)
    kept = slice(burn + thin - 1, steps, thin)                     # emcee's own slicing
    chain = full[kept]
    log_prob = full_log_prob[kept]
    acceptance = accepted / steps
    with np.errstate(invalid="ignore", divide="ignore"):
        # a walker that never moved has a 0/0 autocorrelation: tau NaN, reported below
        tau = thin * np.asarray(emcee.autocorr.integrated_time(chain, tol=0), float)
    settings = {"sampler": "emcee", "emcee_version": emcee.__version__, "moves": moves,
                "walkers": walkers, "steps": steps, "burn": burn, "thin": thin,
                "seed": int(seed), "init_scale": float(init_scale),
                "backend_path": None if backend_path is None else str(backend_path),
                "checkpoint_every": checkpoint_every, "resumed_at_step": resumed_at}
    report = _convergence(posterior, chain, tau, steps - burn, acceptance, burn)
    return PosteriorResult(posterior=posterior, names=posterior.names, chain=chain,
                           log_prob=log_prob, accepted=moved[kept],
                           acceptance_fraction=acceptance,
                           autocorr_time=tau, settings=settings, elapsed_s=elapsed, **report)


# ----------------------------------------------------------------------------- checkpoints
#: identity of a run, compared before resuming it (the format of these keys is versioned)
_CHECKPOINT_FORMAT = 1
#: how long a checkpoint write waits for a reader holding the file's HDF5 lock, in s
_LOCK_WAIT_S = 10.0


def _run_identity(posterior: Posterior, walkers: int, seed: int, moves: str,
                  init_scale: float) -> dict:
    """What must agree between a checkpoint and the run that resumes it."""
    desc = posterior.describe()
    keys = ("model", "aircraft", "band_rad_s", "n_frequencies", "boundary", "noise",
            "noise_form", "parameters")
    return {"format": _CHECKPOINT_FORMAT, "walkers": int(walkers), "seed": int(seed),
            "moves": moves, "init_scale": float(init_scale), **{k: desc[k] for k in keys}}


class _StopRequest:
    """Ctrl-C while sampling: finish the step under way, then stop (main thread only).

    The first SIGINT only sets ``requested``; the sampler stops after the current step,
    stores it and raises :class:`KeyboardInterrupt` from a clean point (not from inside
    the log posterior, where emcee would print a traceback). A second SIGINT acts at once.
    """

    def __enter__(self) -> "_StopRequest":
        self.requested = False
        self._previous = None
        if threading.current_thread() is threading.main_thread():
            previous = signal.getsignal(signal.SIGINT)
            if previous not in (signal.SIG_IGN, None):
                self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        self.requested = True
        signal.signal(signal.SIGINT, self._previous)

    def __exit__(self, *exc_info) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


@contextmanager
def _sigint_deferred():
    """Hold a Ctrl-C until the block is done, then deliver it (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(frame))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if caught:
            if callable(previous):
                previous(signal.SIGINT, caught[0])
            elif previous != signal.SIG_IGN:
                raise KeyboardInterrupt


class _Checkpoint:
    """An emcee HDF5 backend file plus what identifies the run that writes it.

    Layout: emcee's group ``mcmc`` (``chain``, ``log_prob``, ``accepted``, attributes
    ``iteration`` and ``random_state_0..4`` = the generator state after the last stored
    step), written here one chunk per file opening; root attribute ``bayeslat`` (the run
    identity, JSON) and dataset ``bayeslat_start`` (the starting ball).
    """

    def __init__(self, path: Path, walkers: int, n: int):
        self.path = path
        self.backend = emcee.backends.HDFBackend(str(path))
        self.iteration = 0
        self.shape = (walkers, n)

    @classmethod
    def attach(cls, path, identity: dict, start: np.ndarray, *, resume: bool,
               force: bool) -> "_Checkpoint":
        path = Path(path)
        walkers, n = start.shape
        if path.exists() and not path.is_dir() and resume:
            checkpoint = cls(path, walkers, n)
            checkpoint._verify(identity, start)
            return checkpoint
        if path.exists() and not path.is_dir() and not force:
            raise OutputExistsError(f"{path}: checkpoint exists; use --resume to continue "
                                    "it or --force to start over")
        check_writable(path, force=True)

        def create(tmp: Path) -> None:
            with h5py.File(tmp, "w") as f:
                f.attrs["bayeslat"] = json.dumps(identity)
                f.create_dataset("bayeslat_start", data=start)
            emcee.backends.HDFBackend(str(tmp)).reset(walkers, n)

        atomic_write(path, create, force=True)
        return cls(path, walkers, n)

    def _unusable(self, why: str) -> DataError:
        return DataError(f"{self.path}: cannot resume from this checkpoint ({why}); use "
                         "--force to start over, or another --checkpoint")

    def _verify(self, identity: dict, start: np.ndarray) -> None:
        try:
            with h5py.File(self.path, "r") as f:
                stored = json.loads(f.attrs["bayeslat"])
                stored_start = np.asarray(f["bayeslat_start"][...], float)
                group = f["mcmc"]
                shape = (int(group.attrs["nwalkers"]), int(group.attrs["ndim"]))
                self.iteration = int(group.attrs["iteration"])
                sizes = {group[k].shape[0] for k in ("chain", "log_prob")}
                random_state = [v for k, v in sorted(group.attrs.items())
                                if k.startswith("random_state_")]
        except (OSError, KeyError, ValueError, TypeError) as exc:
            raise self._unusable(f"not a bayeslat checkpoint: {type(exc).__name__}: "
                                 f"{' '.join(str(exc).split())}") from None
        for key in sorted(set(identity) | set(stored)):
            if stored.get(key) != identity.get(key):
                raise self._unusable(f"it was made with {key} = {stored.get(key)!r}, this run "
                                     f"has {identity.get(key)!r}")
        if shape != self.shape or stored_start.shape != start.shape:
            raise self._unusable(f"it holds {shape[0]} walkers x {shape[1]} parameters; this "
                                 f"run has {self.shape[0]} x {self.shape[1]}")
        if not np.allclose(stored_start, start, rtol=1e-9, atol=1e-12):
            raise self._unusable("its starting ball differs: other data or another MLE")
        if sizes != {self.iteration}:
            raise self._unusable(f"its arrays hold {sorted(sizes)} steps but it claims "
                                 f"{self.iteration}")
        if self.iteration:
            try:
                np.random.RandomState().set_state(tuple(random_state))
            except (TypeError, ValueError) as exc:
                raise self._unusable(f"its generator state is unusable: {exc}") from None
            self._random_state = tuple(random_state)

    def last_state(self) -> emcee.State:
        """The walkers after the last stored step, with the generator state of that step."""
        with h5py.File(self.path, "r") as f:
            group = f["mcmc"]
            coords = np.asarray(group["chain"][self.iteration - 1], float)
            log_prob = np.asarray(group["log_prob"][self.iteration - 1], float)
        return emcee.State(coords, log_prob=log_prob, random_state=self._random_state)

    def _open_for_append(self):
        deadline = time.monotonic() + _LOCK_WAIT_S
        while True:
            try:
                return h5py.File(self.path, "a")
            except OSError as exc:
                # another process (a reader watching progress) holds the HDF5 file lock
                if "lock" not in str(exc).lower() or time.monotonic() > deadline:
                    raise DataError(f"{self.path}: cannot write the checkpoint "
                                    f"({' '.join(str(exc).split())})") from None
                time.sleep(0.05)

    def append(self, chain: np.ndarray, log_prob: np.ndarray, accepted: np.ndarray,
               random_state) -> None:
        """Store a chunk of steps and the generator state after it, all or nothing on Ctrl-C."""
        k = chain.shape[0]
        with _sigint_deferred(), self._open_for_append() as f:
            group = f["mcmc"]
            if int(group.attrs["iteration"]) != self.iteration:
                raise DataError(f"{self.path}: the checkpoint was changed by another process "
                                f"(it holds {int(group.attrs['iteration'])} steps, this run "
                                f"wrote {self.iteration}); run one sampler per checkpoint")
            end = self.iteration + k
            for name, values in (("chain", chain), ("log_prob", log_prob)):
                group[name].resize(end, axis=0)
                group[name][self.iteration:end] = values
            group["accepted"][:] = group["accepted"][...] + accepted
            for i, value in enumerate(random_state):
                group.attrs[f"random_state_{i}"] = value
            group.attrs["iteration"] = end
        self.iteration = end

    def read(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The whole chain, its log posterior, accepted counts and the starting ball."""
        with h5py.File(self.path, "r") as f:
            group = f["mcmc"]
            return (np.asarray(group["chain"][:self.iteration], float),
                    np.asarray(group["log_prob"][:self.iteration], float),
                    np.asarray(group["accepted"][...], float),
                    np.asarray(f["bayeslat_start"][...], float))


def _starting_ball(posterior: Posterior, walkers: int, scale: float,
                   rng: np.random.Generator) -> np.ndarray:
    fr = posterior.fit_result
    width = posterior.upper - posterior.lower
    known = np.isfinite(fr.crb) & (fr.crb > 0)
    cov = np.diag(np.where(known, 0.0, (1e-4 * width) ** 2))
    idx = np.flatnonzero(known)
    cov[np.ix_(idx, idx)] = np.asarray(fr.covariance)[np.ix_(idx, idx)] * scale ** 2
    start = rng.multivariate_normal(fr.values, cov, size=walkers, method="eigh")
    margin = 1e-9 * width
    return np.clip(start, posterior.lower + margin, posterior.upper - margin)


def _convergence(posterior, chain, tau, n_steps, acceptance, burn) -> dict:
    names = posterior.names
    walkers = chain.shape[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        n_over_tau = n_steps / tau
        ess_tau = n_steps * walkers / tau
    ess = _arviz_ess(names, chain)
    problems: list[str] = []
    for name, t, r in zip(names, tau, n_over_tau):
        if not np.isfinite(t) or t <= 0:
            problems.append(f"{name}: autocorrelation time could not be estimated "
                            f"(tau = {t}); the chain does not move in this parameter")
        elif r < MIN_TAU_MULTIPLE:
            problems.append(f"{name}: chain of {n_steps} kept steps is only {r:.1f} "
                            f"autocorrelation times (tau = {t:.1f} steps); need >= "
                            f"{MIN_TAU_MULTIPLE:g} tau = {math.ceil(MIN_TAU_MULTIPLE * t)} "
                            "steps, and tau itself is unreliable below that")
    for name, e in zip(names, ess):
        if not e >= MIN_ESS:
            problems.append(f"{name}: bulk ESS {e:.0f} < {MIN_ESS:g}")
    finite_tau = tau[np.isfinite(tau)]
    if finite_tau.size and burn < 2 * finite_tau.max():
        problems.append(f"burn-in of {burn} steps is less than 2 autocorrelation times "
                        f"(tau max {finite_tau.max():.1f} steps of "
                        f"{names[int(np.nanargmax(tau))]})")
    acc_mean, acc_min = float(np.mean(acceptance)), float(np.min(acceptance))
    if acc_mean < MIN_MEAN_ACCEPTANCE:
        problems.append(f"mean acceptance fraction {acc_mean:.3f} < {MIN_MEAN_ACCEPTANCE}: "
                        "the proposals are too bold for this posterior")
    if acc_min < MIN_WALKER_ACCEPTANCE:
        problems.append(f"walker {int(np.argmin(acceptance))} accepted only {acc_min:.3f} "
                        f"of its proposals (< {MIN_WALKER_ACCEPTANCE}): a stuck walker")
    notes = _prior_truncation(posterior, chain)
    return {"n_over_tau": n_over_tau, "ess": ess, "ess_tau": ess_tau,
            "converged": not problems, "warnings": tuple(problems + notes)}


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


def _posterior_dataset(names, chain) -> xr.Dataset:
    draws, walkers = chain.shape[:2]
    return xr.Dataset(
        {name: (("chain", "draw"), chain[:, :, i].T) for i, name in enumerate(names)},
        coords={"chain": np.arange(walkers), "draw": np.arange(draws)})


def _arviz_ess(names, chain) -> np.ndarray:
    ess = az.ess(_posterior_dataset(names, chain), method="bulk")
    return np.array([float(ess[name]) for name in names])


# ----------------------------------------------------------------------------- InferenceData
def to_inference_data(result: PosteriorResult):
    """The posterior as arviz InferenceData (arviz 1.x: an ``xarray.DataTree``).

    Groups: ``posterior`` (one variable per parameter, dims ``chain`` = walker, ``draw``),
    ``sample_stats`` (``lp`` log posterior, ``accepted``), ``log_likelihood`` (``Z``,
    dims ``chain, draw, frequency``: the pointwise log-likelihood per frequency for LOO),
    ``observed_data`` (``Z``: output spectra, dims ``frequency, output, part`` with part
    real/imag; ``U`` the input spectra likewise). The attributes of ``posterior`` hold the
    model case, aircraft, band, prior, sampler settings, seed, autocorrelation times,
    acceptance fractions, ESS, MLE and CRB, and the convergence report.
    """
    post = result.posterior
    data = post.likelihood.data
    draws, walkers, n = result.chain.shape
    omega = np.asarray(data.omega, float)
    by_walker = np.swapaxes(result.chain, 0, 1).reshape(-1, n)
    loglik = np.concatenate([post.log_likelihood_per_frequency(by_walker[i:i + _CHUNK])
                             for i in range(0, by_walker.shape[0], _CHUNK)])
    attrs = {**post.describe(), **_jsonable_settings(result.settings),
             "autocorr_time": result.autocorr_time, "n_over_tau": result.n_over_tau,
             "ess_bulk": result.ess, "ess_tau": result.ess_tau,
             "acceptance_fraction": result.acceptance_fraction,
             "acceptance_fraction_mean": float(np.mean(result.acceptance_fraction)),
             "acceptance_fraction_min": float(np.min(result.acceptance_fraction)),
             "converged": int(result.converged), "warnings": json.dumps(list(result.warnings)),
             "mle": np.asarray(post.fit_result.values, float),
             "crb": np.asarray(post.fit_result.crb, float),
             "elapsed_s": float(result.elapsed_s),
             "inference_library": "emcee", "inference_library_version": emcee.__version__}
    posterior = _posterior_dataset(result.names, result.chain).assign_attrs(attrs)
    coords = {"chain": np.arange(walkers), "draw": np.arange(draws)}
    sample_stats = xr.Dataset({"lp": (("chain", "draw"), result.log_prob.T),
                               "accepted": (("chain", "draw"), result.accepted.T)},
                              coords=coords)
    log_likelihood = xr.Dataset(
        {"Z": (("chain", "draw", "frequency"), loglik.reshape(walkers, draws, -1))},
        coords={**coords, "frequency": omega})
    log_likelihood["frequency"].attrs["units"] = "rad/s"
    observed = xr.Dataset(
        {"Z": (("frequency", "output", "part"), _parts(data.Z)),
         "U": (("frequency", "input", "part"), _parts(data.U))},
        coords={"frequency": omega, "output": list(OUTPUT_NAMES), "input": list(INPUT_NAMES),
                "part": ["real", "imag"]})
    observed["frequency"].attrs["units"] = "rad/s"
    return _assemble({"posterior": posterior, "sample_stats": sample_stats,
                      "log_likelihood": log_likelihood, "observed_data": observed})


def _parts(z: np.ndarray) -> np.ndarray:
    return np.stack([np.real(z), np.imag(z)], axis=-1)


def _jsonable_settings(settings: dict) -> dict:
    """netCDF attributes cannot be None: write the absent ones as empty strings."""
    return {k: ("" if v is None else v) for k, v in settings.items()}


def _arviz_major() -> int:
    return int(az.__version__.split(".")[0])


def _assemble(groups: dict[str, xr.Dataset]):
    if _arviz_major() >= 1:
        return xr.DataTree.from_dict(groups)
    return az.InferenceData(**groups)


def save_netcdf(idata, path: str | Path, force: bool = False) -> Path:
    """Write InferenceData to netCDF (h5netcdf) atomically; refuse to overwrite unless ``force``."""
    return atomic_write(path, lambda tmp: idata.to_netcdf(str(tmp), engine="h5netcdf"),
                        force=force)


def load_netcdf(path: str | Path):
    """Read InferenceData written by :func:`save_netcdf`."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such file; expected a POSTERIOR.nc written by bayeslat")
    try:
        return az.from_netcdf(str(path), engine="h5netcdf")
    except (OSError, ValueError) as exc:
        raise DataError(f"{path}: not an InferenceData netCDF file ({exc})") from None


# ----------------------------------------------------------------------------- comparisons
def crosscheck(fit_result: FitResult, posterior_result: PosteriorResult) -> list[dict]:
    """Posterior against MLE and CRB, per parameter (spec 7).

    Each row: ``parameter, mean, sd, mle, crb, shift_crb = (mean - MLE)/CRB,
    sd_crb = sd/CRB, skewness`` (sample standardised third moment), ``flagged`` and
    ``reason``. A row is flagged when ``|shift_crb| > 0.2`` or ``sd_crb`` lies outside
    [0.8, 1.25] (or there is no CRB): there the posterior is not the Gaussian the bound
    describes, and the skewness helps say why.
    """
    if tuple(fit_result.names) != tuple(posterior_result.names):
        raise ModelError("the fit and the posterior have different parameters")
    flat = posterior_result.flat
    mean, sd = flat.mean(axis=0), flat.std(axis=0, ddof=1)
    skew = stats.skew(flat, axis=0)
    rows = []
    for i, name in enumerate(fit_result.names):
        crb, mle = float(fit_result.crb[i]), float(fit_result.values[i])
        with np.errstate(divide="ignore", invalid="ignore"):
            shift, ratio = (mean[i] - mle) / crb, sd[i] / crb
        reasons = []
        if not (np.isfinite(crb) and crb > 0):
            reasons.append("no Cramer-Rao bound")
        else:
            if abs(shift) > CROSSCHECK_SHIFT:
                reasons.append(f"|mean - MLE| = {abs(shift):.2f} CRB > {CROSSCHECK_SHIFT}")
            lo, hi = CROSSCHECK_SD_RATIO
            if not lo <= ratio <= hi:
                reasons.append(f"sd/CRB = {ratio:.2f} outside [{lo}, {hi}]")
        rows.append({"parameter": name, "mean": float(mean[i]), "sd": float(sd[i]),
                     "mle": mle, "crb": crb, "shift_crb": float(shift),
                     "sd_crb": float(ratio), "skewness": float(skew[i]),
                     "flagged": bool(reasons), "reason": "; ".join(reasons)})
    return rows


def posterior_shifts(results_by_case: dict[str, PosteriorResult], truth: dict[str, float],
                     equivalent: dict | None = None) -> list[dict]:
    """Where each case's posterior sits relative to the truth and the equivalent values.

    Parameters
    ----------
    results_by_case : dict of {str: PosteriorResult}
        Posteriors keyed by case (e.g. "I", "II", "III").
    truth : dict of {str: float}
        True derivative values.
    equivalent : dict, optional
        Equivalent (quasi-steady) values: ``{name: value}`` for every case, or
        ``{case: {name: value}}`` per case.

    Returns
    -------
    list of dict
        One row per (derivative, case), derivatives in model order: ``parameter, case,
        mean, sd, truth, z_truth = (mean - truth)/sd, equivalent,
        z_equivalent = (mean - equivalent)/sd`` (None where no value is given). Only
        model parameters (not the boundary nuisance) are listed.
    """
    equivalent = equivalent or {}
    per_case = bool(equivalent) and all(isinstance(v, dict) for v in equivalent.values())
    names: list[str] = []
    for res in results_by_case.values():
        model_names = res.names[:res.posterior.likelihood.n_model]
        names += [nm for nm in model_names if nm not in names]
    rows = []
    for name in names:
        for case, res in results_by_case.items():
            if name not in res.names:
                continue
            draws = res.samples(name)
            mean, sd = float(draws.mean()), float(draws.std(ddof=1))
            eq_map = equivalent.get(case, {}) if per_case else equivalent
            t, e = truth.get(name), eq_map.get(name)
            rows.append({"parameter": name, "case": case, "mean": mean, "sd": sd,
                         "truth": None if t is None else float(t),
                         "z_truth": None if t is None else (mean - t) / sd,
                         "equivalent": None if e is None else float(e),
                         "z_equivalent": None if e is None else (mean - e) / sd})
    return rows


def overlap(samples_a: np.ndarray, samples_b: np.ndarray, *, grid_points: int = 512,
            max_samples: int = 10000) -> float:
    """Bhattacharyya coefficient of two 1-D posteriors: 1 identical, 0 disjoint.

    ``BC = integral sqrt(p_a(x) p_b(x)) dx`` with each density a Gaussian KDE (scipy,
    Scott's bandwidth) evaluated on one common grid spanning both samples plus 4
    bandwidths, integrated by the trapezoid rule. Samples longer than ``max_samples``
    are thinned evenly (deterministic). The KDE's smoothing widens both densities a
    little, which biases BC slightly upward (for N(0,1) vs N(1,1) and 10000 draws:
    +0.003 on exp(-1/8)).
    """
    a, b = (_evenly(np.asarray(x, float).ravel(), max_samples) for x in (samples_a, samples_b))
    if a.size < 2 or b.size < 2:
        raise ModelError("overlap needs at least two samples of each posterior")
    if np.ptp(a) == 0 or np.ptp(b) == 0:
        raise ModelError("overlap needs samples that vary (a constant sample has no density)")
    kde_a, kde_b = stats.gaussian_kde(a), stats.gaussian_kde(b)
    pad = 4 * max(math.sqrt(kde_a.covariance[0, 0]), math.sqrt(kde_b.covariance[0, 0]))
    grid = np.linspace(min(a.min(), b.min()) - pad, max(a.max(), b.max()) + pad, grid_points)
    bc = np.trapezoid(np.sqrt(kde_a(grid) * kde_b(grid)), grid)
    return float(min(bc, 1.0))


def _evenly(x: np.ndarray, limit: int) -> np.ndarray:
    return x if x.size <= limit else x[np.linspace(0, x.size - 1, limit).astype(int)]


def overlaps(result_a: PosteriorResult, result_b: PosteriorResult) -> dict[str, float]:
    """:func:`overlap` for every parameter the two posteriors share."""
    return {name: overlap(result_a.samples(name), result_b.samples(name))
            for name in result_a.names if name in result_b.names}


def compare_models(idatas: dict) -> list[dict]:
    """PSIS-LOO per model on the per-frequency log-likelihood, ranked best first.

    Uses only ``arviz.loo`` (pointwise, variable ``Z``); ``d_elpd`` and ``d_se`` are the
    difference to the best model and its standard error from the pointwise differences
    (as arviz's compare does). Rows: ``model, rank, elpd_loo, se, p_loo, d_elpd, d_se,
    max_pareto_k, n_bad_k`` (k above ``good_k``: 0.7, or arviz 1.x's sample-size
    threshold), ``warning`` and ``messages`` (arviz's warnings, recorded, not hidden).
    """
    if not idatas:
        raise ModelError("compare_models needs at least one model")
    entries = {}
    for label, idata in idatas.items():
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            # arviz's generalised-Pareto fit sums exp() of profile log-likelihoods that
            # overflow to inf for far-off grid points, whose weight is then correctly 0.
            warnings.filterwarnings("ignore", message="overflow encountered",
                                    category=RuntimeWarning)
            res = az.loo(idata, pointwise=True, var_name="Z")
        entries[label] = (res, list(dict.fromkeys(str(w.message) for w in caught)))
    rows = []
    for label, (res, messages) in entries.items():
        k = np.asarray(_loo_field(res, "pareto_k", "pareto_k"), float).ravel()
        good_k = float(_loo_field(res, "good_k", "good_k", default=0.7))
        rows.append({"model": label, "elpd_loo": float(_loo_field(res, "elpd", "elpd_loo")),
                     "se": float(_loo_field(res, "se", "se")),
                     "p_loo": float(_loo_field(res, "p", "p_loo")),
                     "max_pareto_k": float(np.max(k)), "n_bad_k": int(np.sum(k > good_k)),
                     "good_k": good_k, "warning": bool(_loo_field(res, "warning", "warning")),
                     "messages": messages,
                     "_pointwise": np.asarray(_loo_field(res, "elpd_i", "loo_i"), float).ravel()})
    rows.sort(key=lambda r: -r["elpd_loo"])
    best = rows[0]["_pointwise"]
    for rank, row in enumerate(rows, start=1):
        diff = best - row.pop("_pointwise")
        row["rank"] = rank
        row["d_elpd"] = float(diff.sum())
        row["d_se"] = float(math.sqrt(diff.size * np.var(diff))) if rank > 1 else 0.0
    return rows


def _loo_field(res, new: str, old: str, default=None):
    """A field of arviz's ELPDData: attribute ``new`` in 1.x, key ``old`` in 0.x."""
    if hasattr(res, "kind") and hasattr(res, new):
        return getattr(res, new)
    try:
        return res[old]
    except (KeyError, TypeError):
        if default is None:
            raise
        return default


def format_table(rows: list[dict], columns: list[str] | None = None, digits: int = 4) -> str:
    """A plain-text table of rows (as returned by the functions above)."""
    if not rows:
        return ""
    columns = columns or [c for c in rows[0] if not isinstance(rows[0][c], (list, dict))]

    def cell(v):
        if isinstance(v, float):
            return f"{v:.{digits}g}"
        return "" if v is None else str(v)

    text = [[cell(r.get(c)) for c in columns] for r in rows]
    width = [max(len(c), *(len(t[j]) for t in text)) for j, c in enumerate(columns)]
    lines = ["  ".join(c.rjust(w) for c, w in zip(columns, width))]
    lines += ["  ".join(t.rjust(w) for t, w in zip(row, width)) for row in text]
    return "\n".join(lines)
