"""The state sampler's likelihoods in single or double precision."""
import pytest

from introspection import StickyHDPHMM
from introspection.hmm.synthetic import switching_var

from test_hmm_recovery import matched_accuracy


def test_both_precisions_recover_the_modes_and_score_alike():
    data = switching_var(seed=5, d=4, order=2, n_modes=2, n_sequences=5, length=300)
    fits = {p: StickyHDPHMM("ar", order=2, truncation=8, seed=0, progress=False, precision=p)
            .fit(data.sequences[:4], sweeps=80) for p in ("single", "double")}
    for model in fits.values():
        assert matched_accuracy(model.state_sequences_, data.states[:4])[0] >= 0.97
    held = data.sequences[4]
    lls = [m.log_likelihood(held) for m in fits.values()]
    assert abs(lls[0] - lls[1]) < 0.01 * len(held)   # within 0.01 nats per frame


def test_unknown_precision_is_refused():
    with pytest.raises(ValueError, match="precision"):
        StickyHDPHMM(precision="half")
