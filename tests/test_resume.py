"""Long runs lose nothing: checkpoints, Ctrl-C, --resume; loaded files are data only.

The SIGINT test runs the real CLI in a subprocess: ``bayeslat sample`` on a simulated
navion case-III 3211 maneuver (5 % noise), interrupted with SIGINT once its checkpoint
holds a third of the steps (polled through the HDF5 file, read without taking its lock);
then ``--resume`` finishes it, and an uninterrupted run with the same seed must give the
same chain bit for bit.
"""

import io
import math
import os
import re
import signal
import subprocess
import sys
import time
import tokenize
from pathlib import Path

import emcee
import h5py
import numpy as np
import pytest
import xarray as xr

import bayeslat
from bayeslat.inference.arviz_io import save_netcdf, to_inference_data
from bayeslat.inference.checkpoint import sigint_deferred
from bayeslat.inference.posterior import Posterior
from bayeslat.inference.sampler import sample
from bayeslat.cli import main
from bayeslat.cli_parser import NOT_CONVERGED
from bayeslat.errors import DataError, ModelError, OutputExistsError
from bayeslat.data.frequency import FrequencyData
from bayeslat.inference.likelihood import Likelihood
from bayeslat.inference.mle import fit
from bayeslat.model.lateral import LateralModel

STEPS, WALKERS, INTERRUPT_AT = 600, 40, 200
#: the exit statuses of a run that wrote its posterior (3: this short chain did not converge)
WRITTEN = (0, NOT_CONVERGED)


def _cli(*argv, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "bayeslat.cli", *map(str, argv)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **kwargs)


def _iteration(path: Path) -> int:
    """Steps stored in a checkpoint, read without the HDF5 lock (the writer keeps it)."""
    try:
        with h5py.File(path, "r", locking=False) as f:
            return int(f["mcmc"].attrs["iteration"])
    except (OSError, KeyError):
        return -1


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".tmp" in p.name)


def _posterior(path: Path) -> xr.Dataset:
    with xr.open_dataset(path, group="posterior", engine="h5netcdf") as ds:
        return ds.load()


@pytest.fixture(scope="module")
def maneuver(tmp_path_factory):
    folder = tmp_path_factory.mktemp("resume")
    data = folder / "m.csv"
    assert main(["simulate", "--aircraft", "navion", "--model", "III", "--input", "3211",
                 "--noise-fraction", "0.05", "-o", str(data)]) == 0
    return data


def _sample_args(data, out, *extra):
    # --keep-checkpoint: the test reads the checkpoints after the runs
    return ("sample", data, "--aircraft", "navion", "--model", "III", "--walkers", WALKERS,
            "--steps", STEPS, "--seed", 7, "--keep-checkpoint", "-o", out, *extra)


def test_sigint_halfway_then_resume_gives_the_uninterrupted_chain(maneuver, tmp_path):
    out = tmp_path / "POSTERIOR.nc"
    checkpoint = tmp_path / "POSTERIOR.chain.h5"
    proc = _cli(*_sample_args(maneuver, out))
    deadline = time.monotonic() + 300
    while _iteration(checkpoint) < INTERRUPT_AT:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "sampling never reached the interrupt point"
        time.sleep(0.02)
    seen = _iteration(checkpoint)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)

    # interrupted: exit 130, one line, no output, no temporary; the checkpoint is whole
    assert proc.returncode == 130, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert not out.exists()
    assert _leftovers(tmp_path) == []
    stored = emcee.backends.HDFBackend(str(checkpoint), read_only=True)
    held = stored.iteration
    assert seen <= held < STEPS      # the step under way when SIGINT came was stored too
    assert stored.get_chain().shape == (held, WALKERS, 19)

    # a rerun without --resume refuses to start over the checkpoint
    other = tmp_path / "other.nc"
    rerun = _cli(*_sample_args(maneuver, other, "--checkpoint", checkpoint))
    _, err = rerun.communicate(timeout=300)
    assert rerun.returncode == 2 and "--resume" in err and str(checkpoint) in err, err
    assert len(err.strip().splitlines()) == 1 and not other.exists()

    resumed = _cli(*_sample_args(maneuver, out, "--resume"))
    _, err = resumed.communicate(timeout=600)
    assert resumed.returncode in WRITTEN, err
    assert emcee.backends.HDFBackend(str(checkpoint), read_only=True).iteration == STEPS

    straight_out = tmp_path / "straight.nc"
    straight = _cli(*_sample_args(maneuver, straight_out))
    _, err = straight.communicate(timeout=600)
    assert straight.returncode in WRITTEN, err

    a, b = _posterior(out), _posterior(straight_out)
    assert list(a.data_vars) == list(b.data_vars) and len(a.data_vars) == 19
    for name in a.data_vars:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    assert a.attrs["resumed_at_step"] == held and b.attrs["resumed_at_step"] == 0
    np.testing.assert_array_equal(a.attrs["acceptance_fraction"], b.attrs["acceptance_fraction"])
    np.testing.assert_array_equal(a.attrs["autocorr_time"], b.attrs["autocorr_time"])
    whole = [emcee.backends.HDFBackend(str(p), read_only=True)
             for p in (checkpoint, tmp_path / "straight.chain.h5")]
    np.testing.assert_array_equal(whole[0].get_chain(), whole[1].get_chain())
    np.testing.assert_array_equal(whole[0].get_log_prob(), whole[1].get_log_prob())
    np.testing.assert_array_equal(whole[0].accepted, whole[1].accepted)
    assert _leftovers(tmp_path) == []


# ------------------------------------------------------------- the same, in-process and fast
T = 30.0
OMEGA = 2 * math.pi * np.arange(1, 41) / T


@pytest.fixture(scope="module")
def posterior():
    model = LateralModel("navion", case="III")
    rng = np.random.default_rng(3)
    U = 0.01 * (rng.standard_normal((OMEGA.size, 2)) + 1j * rng.standard_normal((OMEGA.size, 2)))
    Y = model.response(model.theta0, OMEGA, U, None)
    sd = 0.05 * np.sqrt(np.mean(np.abs(Y) ** 2, axis=0))
    Z = Y + sd * (rng.standard_normal(Y.shape) + 1j * rng.standard_normal(Y.shape)) / math.sqrt(2)
    data = FrequencyData(omega=OMEGA, Z=Z, U=U, duration=T, natural=True, detrended=False,
                         x_start=np.zeros(4), x_end=np.zeros(4), band=(OMEGA[0], OMEGA[-1]),
                         source="synthetic")
    likelihood = Likelihood(model, data, boundary="none")
    return Posterior(likelihood, fit(likelihood))


RUN = dict(walkers=32, burn=10, seed=11, checkpoint_every=20)


@pytest.fixture(scope="module")
def straight(posterior):
    return sample(posterior, steps=60, **RUN)


def _interrupting(posterior, after_calls, how):
    """The posterior, with Ctrl-C arriving inside its ``after_calls``-th evaluation.

    ``how="signal"``: a real SIGINT to this process (the sampler's handler turns it into
    a stop after the step); ``"exception"``: KeyboardInterrupt raised in the log
    posterior itself, as a second, impatient Ctrl-C would.
    """
    calls = {"n": 0}
    log_prob = posterior.log_prob

    def interrupted(theta):
        calls["n"] += 1
        if calls["n"] == after_calls:
            if how == "exception":
                raise KeyboardInterrupt
            os.kill(os.getpid(), signal.SIGINT)
        return log_prob(theta)

    clone = object.__new__(Posterior)
    clone.__dict__.update(posterior.__dict__)
    clone.log_prob = interrupted
    return clone, calls


# emcee evaluates the initial ensemble once, then at every step the whole of it (the
# default moves' independence proposal), halves (DE) or quarters (snooker): with this
# seed call 70 falls in step 46, inside the third chunk of 20
AT_CALL = 70


def test_sigint_stores_the_step_under_way_and_resume_finishes_the_chain(posterior, straight,
                                                                         tmp_path):
    path = tmp_path / "chain.h5"
    clone, _ = _interrupting(posterior, AT_CALL, "signal")
    with pytest.raises(KeyboardInterrupt, match="--resume") as info:
        sample(clone, steps=60, backend_path=path, **RUN)
    stopped = int(re.search(r"after (\d+) of 60 steps", str(info.value)).group(1))
    assert 40 < stopped < 60 and str(path) in str(info.value)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert emcee.backends.HDFBackend(str(path), read_only=True).iteration == stopped
    assert _leftovers(tmp_path) == []
    resumed = sample(posterior, steps=60, backend_path=path, resume=True, **RUN)
    np.testing.assert_array_equal(resumed.chain, straight.chain)
    np.testing.assert_array_equal(resumed.log_prob, straight.log_prob)
    np.testing.assert_array_equal(resumed.accepted, straight.accepted)
    np.testing.assert_array_equal(resumed.acceptance_fraction, straight.acceptance_fraction)
    np.testing.assert_array_equal(resumed.autocorr_time, straight.autocorr_time)
    assert resumed.settings["resumed_at_step"] == stopped


def test_hard_interrupt_loses_at_most_the_chunk_under_way(posterior, straight, tmp_path):
    path = tmp_path / "chain.h5"
    clone, _ = _interrupting(posterior, AT_CALL, "exception")
    with pytest.raises(KeyboardInterrupt):
        sample(clone, steps=60, backend_path=path, **RUN)
    assert emcee.backends.HDFBackend(str(path), read_only=True).iteration == 40
    resumed = sample(posterior, steps=60, backend_path=path, resume=True, **RUN)
    np.testing.assert_array_equal(resumed.chain, straight.chain)
    assert resumed.settings["resumed_at_step"] == 40


def test_sigint_without_a_checkpoint_still_stops_cleanly(posterior):
    clone, _ = _interrupting(posterior, AT_CALL, "signal")
    with pytest.raises(KeyboardInterrupt, match=r"after \d+ of 60 steps$"):
        sample(clone, steps=60, **RUN)


def test_a_run_can_be_extended_and_a_complete_one_is_read_not_rerun(posterior, straight,
                                                                     tmp_path):
    path = tmp_path / "chain.h5"
    sample(posterior, steps=30, backend_path=path, **RUN)   # 30: not a chunk multiple
    longer = sample(posterior, steps=60, backend_path=path, resume=True, **RUN)
    np.testing.assert_array_equal(longer.chain, straight.chain)
    clone, calls = _interrupting(posterior, 1, "exception")
    again = sample(clone, steps=60, backend_path=path, resume=True, **RUN)
    assert calls["n"] == 0
    np.testing.assert_array_equal(again.chain, straight.chain)
    with pytest.raises(ModelError, match="holds 60 steps"):
        sample(posterior, steps=40, backend_path=path, resume=True, **RUN)


def test_checkpoint_interval_does_not_change_the_chain(posterior, straight, tmp_path):
    other = sample(posterior, steps=60, backend_path=tmp_path / "c.h5",
                   **{**RUN, "checkpoint_every": 7})
    np.testing.assert_array_equal(other.chain, straight.chain)


def test_existing_checkpoint_is_refused_unless_resume_or_force(posterior, straight, tmp_path):
    path = tmp_path / "chain.h5"
    sample(posterior, steps=20, backend_path=path, **RUN)
    with pytest.raises(OutputExistsError, match="--resume"):
        sample(posterior, steps=60, backend_path=path, **RUN)
    fresh = sample(posterior, steps=60, backend_path=path, force=True, **RUN)
    np.testing.assert_array_equal(fresh.chain, straight.chain)
    assert fresh.settings["resumed_at_step"] == 0


@pytest.mark.parametrize("change, words", [
    ({"seed": 12}, "seed"), ({"walkers": 34}, "walkers"), ({"moves": "stretch"}, "moves"),
    ({"init_scale": 0.5}, "init_scale")])
def test_resume_refuses_a_checkpoint_of_another_run(posterior, tmp_path, change, words):
    path = tmp_path / "chain.h5"
    sample(posterior, steps=20, backend_path=path, **RUN)
    with pytest.raises(DataError, match=words) as info:
        sample(posterior, steps=40, backend_path=path, resume=True, **{**RUN, **change})
    assert str(path) in str(info.value) and "--force" in str(info.value)


def test_resume_refuses_another_posterior(posterior, tmp_path):
    path = tmp_path / "chain.h5"
    sample(posterior, steps=20, backend_path=path, **RUN)
    moved = object.__new__(Posterior)
    moved.__dict__.update(posterior.__dict__)
    fr = posterior.fit_result
    moved.fit_result = type(fr)(**{**fr.__dict__, "values": fr.values + 1e-3 * fr.crb})
    with pytest.raises(DataError, match="starting ball"):
        sample(moved, steps=40, backend_path=path, resume=True, **RUN)


@pytest.mark.parametrize("damage", ["garbage", "empty", "foreign hdf5", "truncated"])
def test_resume_from_a_damaged_checkpoint_is_a_data_error(posterior, tmp_path, damage):
    path = tmp_path / "chain.h5"
    if damage == "garbage":
        path.write_bytes(os.urandom(4096))
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "foreign hdf5":
        emcee.backends.HDFBackend(str(path)).reset(32, posterior.n)
    else:
        sample(posterior, steps=20, backend_path=path, **RUN)
        path.write_bytes(path.read_bytes()[:2000])
    with pytest.raises(DataError, match="cannot resume") as info:
        sample(posterior, steps=40, backend_path=path, resume=True, **RUN)
    assert str(path) in str(info.value)


def test_resume_without_a_checkpoint_starts_from_the_beginning(posterior, straight, tmp_path):
    result = sample(posterior, steps=60, backend_path=tmp_path / "new.h5", resume=True,
                    **RUN)
    np.testing.assert_array_equal(result.chain, straight.chain)


def test_ctrl_c_during_a_checkpoint_write_is_held_until_it_is_complete():
    done = []
    with pytest.raises(KeyboardInterrupt):
        with sigint_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            done.append("write finished")
    assert done == ["write finished"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_ctrl_c_while_writing_the_posterior_leaves_the_previous_file(straight, tmp_path,
                                                                     monkeypatch):
    path = tmp_path / "POSTERIOR.nc"
    idata = to_inference_data(straight)
    save_netcdf(idata, path)
    before = path.read_bytes()
    real = type(idata).to_netcdf

    def interrupted(self, filename, *args, **kwargs):
        real(self, filename, *args, **kwargs)
        with open(filename, "r+b") as fh:     # half-way: garble what was written
            fh.truncate(100)
        raise KeyboardInterrupt

    monkeypatch.setattr(type(idata), "to_netcdf", interrupted)
    with pytest.raises(KeyboardInterrupt):
        save_netcdf(idata, path, force=True)
    assert path.read_bytes() == before
    assert _leftovers(tmp_path) == []


# ------------------------------------------------------------------------ data, never code
#: names whose use would let a loaded file run code
_CODE_LOADERS = {"pickle", "cPickle", "_pickle", "dill", "cloudpickle", "marshal", "shelve",
                 "eval", "exec", "__import__", "read_pickle", "joblib"}


def _code_loading(path: Path) -> list[str]:
    found = []
    tokens = list(tokenize.generate_tokens(io.StringIO(path.read_text()).readline))
    names = [t for t in tokens if t.type == tokenize.NAME]
    for tok in names:
        if tok.string in _CODE_LOADERS or "pickle" in tok.string.lower() and tok.string != "allow_pickle":
            found.append(f"{path}:{tok.start[0]}: {tok.string}")
    for i, tok in enumerate(tokens):
        if tok.string == "allow_pickle":
            following = [t.string for t in tokens[i + 1:i + 3]]
            if following != ["=", "False"]:
                found.append(f"{path}:{tok.start[0]}: allow_pickle{''.join(following)}")
        if tok.type == tokenize.NAME and tok.string == "load":
            if i >= 2 and tokens[i - 2].string == "yaml":
                found.append(f"{path}:{tok.start[0]}: yaml.load")
    return found


def _sources(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*.py") if "__pycache__" not in p.parts)


def test_no_pickle_or_eval_in_the_package():
    files = _sources(Path(bayeslat.__file__).parent)
    assert len(files) > 10
    assert [hit for f in files for hit in _code_loading(f)] == []


STUDIES = Path(bayeslat.__file__).parent.parent / "studies"


@pytest.mark.skipif(not STUDIES.is_dir(), reason="no studies folder")
def test_no_pickle_or_eval_in_the_studies():
    assert [hit for f in _sources(STUDIES) for hit in _code_loading(f)] == []


def test_the_code_loading_scan_would_catch_them(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import pickle\nx = eval(text)\nnp.load(p, allow_pickle=True)\n"
                   "exec(code)\nyaml.load(f)\n")
    hits = _code_loading(bad)
    assert len(hits) == 5, hits
    good = tmp_path / "good.py"
    good.write_text("np.load(p, allow_pickle=False)\n# pickle in a comment is fine\n"
                    "s = 'eval( in a string'\nyaml.safe_load(f)\n")
    assert _code_loading(good) == []
