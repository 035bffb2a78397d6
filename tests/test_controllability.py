"""The PBH test against python-control's controllability matrix and constructed examples."""

import control
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from omnispin.toolbox.controllability import cluster_eigenvalues, pbh_test


def ctrb_sigma_ratio(A, B):
    """sigma_min / sigma_max of python-control's controllability matrix."""
    sigma = np.linalg.svd(control.ctrb(A, B), compute_uv=False)
    return sigma[-1] / sigma[0]


def random_orthogonal(rng, n):
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return q


def uncontrollable_pair(rng, n_c, n_u, shift):
    """(A, B) with an uncontrollable block whose eigenvalues are ``shift`` + noise."""
    A11 = rng.normal(size=(n_c, n_c))
    A12 = rng.normal(size=(n_c, n_u))
    A22 = np.diag(shift + rng.uniform(-0.5, 0.5, size=n_u))
    B1 = rng.normal(size=(n_c, 1))
    T = random_orthogonal(rng, n_c + n_u)
    A = T @ np.block([[A11, A12], [np.zeros((n_u, n_c)), A22]]) @ T.T
    B = T @ np.vstack([B1, np.zeros((n_u, 1))])
    return A, B


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 6))
def test_random_pairs_agree_with_ctrb_rank(seed, n):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, 1))
    ratio = ctrb_sigma_ratio(A, B)
    assume(ratio > 1e-6)  # compare only where the controllability matrix is unambiguous
    assert pbh_test(A, B).controllable


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_c=st.integers(1, 4), n_u=st.integers(1, 3))
def test_uncontrollable_pairs_agree_with_ctrb_rank(seed, n_c, n_u):
    rng = np.random.default_rng(seed)
    A, B = uncontrollable_pair(rng, n_c, n_u, shift=2.0)
    result = pbh_test(A, B)
    assert ctrb_sigma_ratio(A, B) < 1e-9
    assert not result.controllable
    assert not result.stabilizable  # the uncontrollable modes are unstable (Re ~ 2)


def test_stable_uncontrollable_mode_is_stabilizable(rng):
    A, B = uncontrollable_pair(rng, 3, 2, shift=-3.0)
    result = pbh_test(A, B)
    assert not result.controllable and result.stabilizable
    assert all(m.eigenvalue.real < 0 for m in result.uncontrollable_modes)


def test_uncontrollable_mode_on_the_imaginary_axis_is_not_stabilizable():
    A = np.array([[0.0, 5.0, 0.0], [-5.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    B = np.array([[0.0], [0.0], [1.0]])
    result = pbh_test(A, B)
    assert not result.stabilizable
    assert {round(abs(m.eigenvalue.imag), 9) for m in result.uncontrollable_modes} == {5.0}


@pytest.mark.parametrize("size", [2, 3, 4])
def test_defective_eigenvalue_is_clustered(size, rng):
    """A Jordan block whose eigenvalue is computed inexactly, controlled from its top only."""
    J = 2.0 * np.eye(size) + np.diag(np.ones(size - 1), 1)
    T = random_orthogonal(rng, size + 1)
    A = T @ np.block([[J, np.zeros((size, 1))], [np.zeros((1, size)), -1.0]]) @ T.T
    B_ctrl = T @ np.r_[np.zeros(size - 1), 1.0, 1.0].reshape(-1, 1)
    B_unctrl = T @ np.r_[np.zeros(size), 1.0].reshape(-1, 1)
    assert len(cluster_eigenvalues(*np.linalg.eig(A))) == 2
    assert pbh_test(A, B_ctrl).controllable
    assert ctrb_sigma_ratio(A, B_ctrl) > 1e-8
    assert not pbh_test(A, B_unctrl).controllable


def test_partially_uncontrollable_jordan_block():
    """v^T B = 0 for the left eigenvector of a 2x2 Jordan block: sigma ~ sqrt(eps) per copy."""
    rng = np.random.default_rng(3)
    T = random_orthogonal(rng, 3)
    J = np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -2.0]])
    A = T @ J @ T.T
    B = T @ np.array([[1.0], [0.0], [1.0]])
    assert ctrb_sigma_ratio(A, B) < 1e-9
    assert not pbh_test(A, B).controllable


def test_close_distinct_eigenvalues_are_tested_separately():
    """A controllable mode 1e-4 away from a Jordan block is not merged with it."""
    w = 70.0
    A = np.zeros((4, 4))
    A[0:2, 0:2] = [[0.0, w], [-w, 0.0]]
    A[2:4, 2:4] = [[0.0, w * (1 + 1e-4)], [-w * (1 + 1e-4), 0.0]]
    B = np.array([[1.0], [0.0], [1.0], [0.0]])
    assert ctrb_sigma_ratio(A, B) > 1e-12
    assert pbh_test(A, B).controllable
