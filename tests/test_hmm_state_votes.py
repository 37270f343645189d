"""The chain's segmentation estimate: per frame the state held most often, across relabellings."""
import numpy as np
import pytest

from introspection.hmm.state_votes import StateVotes


def test_mode_is_the_most_frequent_state_in_the_last_sweeps_labels():
    votes = StateVotes(6, 3)
    for z in ([0, 0, 1, 1, 2, 2], [0, 1, 1, 1, 2, 2], [0, 0, 1, 1, 2, 1]):
        votes.add(np.array(z))
    np.testing.assert_array_equal(votes.mode(), [0, 0, 1, 1, 2, 2])
    # the same chain with its labels permuted from the second sweep on (a relabelled state keeps
    # its votes), and the estimate is in the labels of the last sweep
    votes = StateVotes(6, 3)
    perm = np.array([2, 0, 1])
    votes.add(np.array([0, 0, 1, 1, 2, 2]))
    for z in ([0, 1, 1, 1, 2, 2], [0, 0, 1, 1, 2, 1]):
        votes.add(perm[np.array(z)])
    np.testing.assert_array_equal(votes.mode(), perm[[0, 0, 1, 1, 2, 2]])


def test_votes_need_one_state_per_frame_and_a_sweep():
    votes = StateVotes(4, 2)
    with pytest.raises(ValueError, match="no sweep"):
        votes.mode()
    with pytest.raises(ValueError, match="3 states for 4 frames"):
        votes.add(np.zeros(3, int))
