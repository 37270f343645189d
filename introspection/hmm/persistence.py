"""Saving and loading fitted models: one .npz of plain arrays (no pickle) with a JSON header."""
from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from atomic_io import atomic_write
from introspection.hmm.emissions import RegressionPrior
from introspection.hmm.samples import PosteriorSamples

FORMAT = "sticky-hdp-hmm/1"
_SAMPLE_FIELDS = ("W", "lognorm", "log_pi0", "log_Pi", "beta", "concentrations", "occupancy")
_PRIOR_ARGUMENTS = ("K", "M", "S0", "mu0")  # constructor arguments that may be arrays


def _settings(model) -> dict:
    return {
        "emission": model.emission, "order": model.order, "truncation": model.truncation,
        "seed": model.seed if isinstance(model.seed, (int, type(None))) else None,
        "fixed": model.fixed, "gamma_prior": model.gamma_prior,
        "alpha_kappa_prior": model.alpha_kappa_prior, "rho_prior": model.rho_prior,
        "S0_scale": model.S0_scale, "S0_source": model.S0_source, "kappa0": model.kappa0,
        "burn_in": model.burn_in, "thin": model.thin,
        "nu0": None if model.nu0 is None else float(model.nu0),
        # the prior as the user gave it (None: the default, "array": stored as arguments_NAME),
        # so that a loaded model refits with the same prior
        "arguments": {name: _argument(getattr(model, name)) for name in _PRIOR_ARGUMENTS},
    }


def _argument(value):
    if value is None or np.isscalar(value):
        return None if value is None else float(value)
    return "array"


def save_model(model, path) -> None:
    """Write `model` to `path` (a .npz file), atomically: a crash never leaves half a file."""
    samples = model._fitted()
    path = Path(path)
    header = {"format": FORMAT, "settings": _settings(model), "dim": model.dim_,
              "nu0": model.prior_.nu0}
    arrays = {f"sample_{name}": getattr(samples, name) for name in _SAMPLE_FIELDS}
    arrays.update(
        prior_M=model.prior_.M, prior_K=model.prior_.K, prior_S0=model.prior_.S0,
        state_lengths=np.array([len(z) for z in model.state_sequences_], dtype=np.int64),
        states=np.concatenate(model.state_sequences_).astype(np.int64),
        **{f"trace_{k}": v for k, v in model.trace_.items()},
        header=np.array(json.dumps(header)),
        **{f"arguments_{name}": np.asarray(getattr(model, name), dtype=np.float64)
           for name in _PRIOR_ARGUMENTS if _argument(getattr(model, name)) == "array"},
    )
    with atomic_write(path, "wb", mkdir=True) as fh:
        np.savez(fh, **arrays)


def read_arrays(path) -> dict[str, np.ndarray]:
    """Every array of a .npz file; a truncated or foreign file raises ValueError naming it (a
    missing one FileNotFoundError)."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        raise ValueError(f"{path}: not a readable model file ({exc}): restore it or retrain") from exc


def load_model(cls, path):
    """Read a model written by `save_model`; a foreign or inconsistent file raises ValueError."""
    path = Path(path)
    data = read_arrays(path)
    if "header" not in data:
        raise ValueError(f"{path}: not a model file (no header)")
    header = json.loads(str(data["header"]))
    if header.get("format") != FORMAT:
        raise ValueError(f"{path}: model format {header.get('format')!r}, this version reads {FORMAT!r}")
    st = header["settings"]
    arguments = {}
    for name, value in st.get("arguments", {}).items():
        if value == "array":
            if f"arguments_{name}" not in data:
                raise ValueError(f"{path}: missing array arguments_{name}")
            value = data[f"arguments_{name}"]
        arguments[name] = value
    model = cls(st["emission"], order=st["order"] or 1, truncation=st["truncation"], seed=st["seed"],
                gamma=st["fixed"]["gamma"], alpha_plus_kappa=st["fixed"]["alpha_plus_kappa"],
                rho=st["fixed"]["rho"], gamma_prior=st["gamma_prior"],
                alpha_kappa_prior=st["alpha_kappa_prior"], rho_prior=st["rho_prior"],
                S0_scale=st["S0_scale"], S0_source=st["S0_source"], kappa0=st["kappa0"],
                burn_in=st["burn_in"], thin=st["thin"], nu0=st.get("nu0"), **arguments)
    try:
        samples = PosteriorSamples(*(data[f"sample_{name}"] for name in _SAMPLE_FIELDS))
    except KeyError as exc:
        raise ValueError(f"{path}: missing array {exc.args[0]}") from exc
    d, L = int(header["dim"]), model.truncation
    m = d * model.order if model.emission == "ar" else 1
    S = samples.W.shape[0]
    expected = {"W": (S, L, d, m + d), "lognorm": (S, L), "log_pi0": (S, L), "log_Pi": (S, L, L),
                "beta": (S, L), "concentrations": (S, 3), "occupancy": (S, L)}
    for name, shape in expected.items():
        if getattr(samples, name).shape != shape:
            raise ValueError(f"{path}: array {name} has shape {getattr(samples, name).shape}, "
                             f"expected {shape}")
    model.samples_ = samples
    model.dim_ = d
    model.prior_ = RegressionPrior(M=data["prior_M"], K=data["prior_K"], nu0=header["nu0"],
                                   S0=data["prior_S0"])
    lengths = data["state_lengths"]
    if lengths.sum() != len(data["states"]):
        raise ValueError(f"{path}: state sequences do not match their lengths")
    model.state_sequences_ = np.split(data["states"], np.cumsum(lengths)[:-1])
    model.trace_ = {k[len("trace_"):]: v for k, v in data.items() if k.startswith("trace_")}
    return model
