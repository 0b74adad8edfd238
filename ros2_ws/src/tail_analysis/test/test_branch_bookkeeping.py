"""Diagram bookkeeping: every branch ends at the branch point it reaches; pitchforks of the Z2 system are symmetric.

Parametric excitation with cubic velocity feedback (ch. 3) at 3.2 g, G = 1e-8 ... 1e-5 s/ue^2: the four pitchforks of
the trivial solution (the edges of the two instability tongues) are connected pairwise by branches whose connection
changes with the gain. Each end of a branch is checked independently of the bookkeeping: near the trivial solution a
pitchfork's branch is x ~ z phi (phi the null vector of f_x there), so the branch's own last points must run along
the null vector of the branch point it is recorded to end at -- and not along another pitchfork's -- and reach it
without a jump.
"""

import numpy as np
import pytest

from tail_analysis.continuation import trace_diagram
from tail_analysis.modulation import CaseConfig, ModulationSystem
from tail_common.parameters import load_plant_parameters

PLANT = load_plant_parameters()
GAINS = (1e-8, 1e-7, 1e-6, 1e-5)


@pytest.fixture(scope="module")
def diagrams():
    case = CaseConfig(case="parametric_cubic", amplitude_g=3.2, frequency_hz=18.0)
    return {g: trace_diagram(ModulationSystem(PLANT, case.replace(gain=g)), "frequency_hz", (11.0, 21.0),
                             ) for g in GAINS}


def _null_vector(system, frequency_hz):
    _, _, vt = np.linalg.svd(system.at("frequency_hz", frequency_hz).jacobian(np.zeros(system.dimension)))
    return vt[-1]


def _end_check(system, branch, end, pitchforks):
    """(recorded pitchfork, the pitchfork whose null vector the branch's last small points follow, jump in Hz)."""
    order = slice(None) if end == 0 else slice(None, None, -1)
    lam, x = branch.parameter[order], branch.x[order]
    assert np.abs(x[0]).max() == 0.0
    amp = np.abs(x).max(axis=1)
    near = np.flatnonzero((amp > 0.0) & (amp < 0.5))
    assert near.size >= 3, "the branch must reach its pitchfork through small amplitudes"
    direction = x[near[0]] / np.linalg.norm(x[near[0]])
    alignment = {f: abs(float(_null_vector(system, f) @ direction)) for f in pitchforks}
    followed = max(alignment, key=alignment.get)
    assert alignment[followed] > 0.99
    assert all(a < 0.9 for f, a in alignment.items() if f != followed)
    return lam[0], followed, abs(lam[near[0]] - lam[0])


@pytest.mark.parametrize("gain", GAINS)
def test_every_branch_ends_at_the_pitchfork_it_reaches(diagrams, gain):
    d = diagrams[gain]
    trivial = d.branches[0]
    pitchforks = [sp.parameter for sp in trivial.special if sp.kind == "branch_point"]
    assert len(pitchforks) == 4
    connected = 0
    for b in d.branches[1:]:
        for end in (0, -1):
            if np.abs(b.x[end]).max() != 0.0:
                continue
            recorded, followed, jump = _end_check(d.system, b, end, pitchforks)
            assert recorded == pytest.approx(followed, abs=1e-9)
            # No spurious last segment: the last small point is within a millihertz of the pitchfork.
            assert jump < 1e-3
            connected += 1
    # All four pitchforks' branches are accounted for, each end at one pitchfork (the images are not traced).
    assert connected == 4


@pytest.mark.parametrize("gain", GAINS)
def test_pitchforks_of_the_symmetric_system_are_never_transcritical(diagrams, gain):
    d = diagrams[gain]
    labels = [sp.criticality for sp in d.bifurcations("branch_point") if np.abs(sp.x).max() == 0.0]
    assert labels and set(labels) <= {"subcritical", "supercritical"}
    # Both ends of a branch that connects two pitchforks carry the label of their own pitchfork.
    trivial = {round(sp.parameter, 9): sp.criticality for sp in d.branches[0].special if sp.kind == "branch_point"}
    for b in d.branches[1:]:
        for sp in b.special:
            if sp.kind == "branch_point" and np.abs(sp.x).max() == 0.0:
                assert sp.criticality == trivial[round(sp.parameter, 9)]


def test_the_fold_pair_beside_the_lowest_pitchfork_at_g_1e_6_is_resolved(diagrams):
    # Locally the branch leaves the pitchfork on the stable side, folds back and forth under 2 ue, and reads as
    # supercritical from there on: both folds are reported, as is the criticality at 5 ue.
    d = diagrams[1e-6]
    lowest = min(sp.parameter for sp in d.branches[0].special if sp.kind == "branch_point")
    (b,) = [b for b in d.branches if b.origin.startswith("branch point") and b.parameter[0] == pytest.approx(lowest)]
    small = [sp for sp in b.special if sp.kind == "fold" and sp.amplitudes_ue.max() < 2.0]
    assert len(small) == 2
    pitchfork = [sp for sp in d.branches[0].special if sp.parameter == lowest][0]
    assert pitchfork.criticality == "supercritical" and pitchfork.local_criticality == "supercritical"
