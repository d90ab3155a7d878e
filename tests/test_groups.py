"""GrouPS correctness (reference/groups.md); which learner wins belongs to the benchmarks."""
import json

import numpy as np
import pytest

from learning import groups as G
from learning.groups import GrouPS, GroupsConfig
from learning.policy import PeriodicPolicy

PAPER = PeriodicPolicy()
RICH = PeriodicPolicy(basis="harmonics", J=6)


def quadratic(policy, target):
    def f(theta):
        a = np.einsum("ndj,jt->ndt", theta, policy.phi)
        at = np.einsum("dj,jt->dt", target, policy.phi)
        return -np.mean((a - at) ** 2, axis=(1, 2))
    return f


def learner(policy=PAPER, seed=0, **kw):
    return GrouPS(policy, GroupsConfig(**kw), rng=np.random.default_rng(seed))


@pytest.mark.parametrize("groups", [((0, 1), (2, 3)), ((0,), (1, 2, 3)), ((0,), (1,), (2,), (3,)), ((0, 1, 2, 3),)])
def test_shapes_for_mixed_group_sizes(groups):
    g = learner(groups=groups, rank=1)
    theta = g.ask(np.random.default_rng(1))
    assert theta.shape == (20, 4, 10)
    g.tell(theta, -np.sum(theta**2, axis=(1, 2)))
    assert g.mean().shape == (4, 10) and g.post.Omega.shape == (4, 3)
    assert g.post.Sigma_M.shape == (len(groups), 10, 10) and g.post.tau_shape.shape == (len(groups),)


def test_sampler_covariance_matches_the_model():
    g = learner(RICH, groups=((0, 1), (2, 3)), mode="consistent")  # no anti-convergence factor
    rng = np.random.default_rng(3)
    g.post.Omega = rng.standard_normal((4, 3)) * 0.2
    g.post.tau_shape[:] = [1.0, 1.0]
    g.post.tau_rate[:] = [1 / 40.0, 1 / 10.0]
    theta = g.ask(rng, n=40000)
    t = 5
    a = theta @ RICH.phi[:, t]  # (n, 4)
    s_t = float(RICH.phi[:, t] @ RICH.phi[:, t])
    W = g.post.Omega
    expected = s_t * (W @ W.T + np.diag([1 / 40, 1 / 40, 1 / 10, 1 / 10]))
    cov = np.cov(a.T)
    assert np.allclose(cov, expected, atol=0.06 * np.abs(expected).max())
    # across groups the covariance is s_t W^(0) W^(1)^T: the shared latent couples them
    assert np.allclose(cov[:2, 2:], s_t * W[:2] @ W[2:].T, atol=0.06 * np.abs(expected).max())


def test_components_of_m_outside_the_basis_span_are_unchanged():
    g = learner()
    rng = np.random.default_rng(4)
    g.post.M = rng.standard_normal((4, 10))
    u, _, _ = np.linalg.svd(PAPER.phi)
    null, span = u[:, 2:], u[:, :2]  # (J, 8) directions theta @ phi cannot see, (J, 2) the ones it can
    M0 = g.post.M.copy()
    theta = g.ask(rng)
    g.tell(theta, quadratic(PAPER, rng.standard_normal((4, 10)))(theta))
    assert np.allclose(g.mean() @ null, M0 @ null, atol=1e-9)
    assert not np.allclose(g.mean() @ span, M0 @ span, atol=1e-3)  # the visible part did move


def test_scaling_and_permuting_rewards_leave_the_update_unchanged():
    rng = np.random.default_rng(5)
    theta = learner().ask(rng)
    r = quadratic(PAPER, rng.standard_normal((4, 10)) * 0.3)(theta)
    base = learner()
    base.tell(theta, r)
    for transform in ("exp", "shift", "rank"):
        a, b, c = learner(transform=transform), learner(transform=transform), learner(transform=transform)
        a.tell(theta, r)
        b.tell(theta, 7.5 * r)
        perm = rng.permutation(len(r))
        c.tell(theta[perm], r[perm])
        assert np.allclose(a.mean(), b.mean(), atol=1e-9) and np.allclose(a.mean(), c.mean(), atol=1e-8)
    pos = r - r.min() + 1.0
    a, b = learner(transform="none"), learner(transform="none")
    a.tell(theta, pos)
    b.tell(theta, 3.0 * pos)
    assert np.allclose(a.mean(), b.mean(), atol=1e-9)


def test_without_latents_the_m_update_is_weighted_ridge_regression():
    g = learner(RICH, latent=0)
    rng = np.random.default_rng(6)
    theta = g.ask(rng)
    r = quadratic(RICH, rng.standard_normal((4, 6)))(theta)
    M_old = g.post.M.copy()
    X = g.data(theta, r)
    g.tell(theta, r)
    tau = G.tau_mean(g.post)
    for m, rows in enumerate(g.groups):
        prec = tau[m] * X.Cphi + np.eye(6) / g.config.sigma_m2
        rhs = tau[m] * (X.A[rows] * X.c) @ X.Phi.T + M_old[rows] / g.config.sigma_m2
        assert np.allclose(g.post.M[rows], np.linalg.solve(prec, rhs.T).T, atol=1e-10)


@pytest.mark.parametrize("rank", [1, 3])
def test_bound_never_decreases_in_consistent_mode(rank):
    rng = np.random.default_rng(7)
    target = rng.standard_normal((4, 10)) * 0.3
    g = learner(rank=rank, max_passes=60, tol=0.0, mode="consistent")
    f = quadratic(PAPER, target)
    for _ in range(4):
        theta = g.ask(rng)
        g.tell(theta, f(theta))
        trace = np.array(g.last_trace)
        assert len(trace) >= 10
        assert np.all(np.diff(trace) >= -1e-9 * np.abs(trace[1:])), np.diff(trace).min()


def test_group_factors_are_recovered_from_synthetic_data():
    rng = np.random.default_rng(8)
    W = np.array([[0.4, 0.0], [0.3, 0.1], [-0.35, 0.05], [0.25, -0.1]])  # a synergy spanning both groups
    tau = np.array([100.0, 400.0])
    N = 400
    Z = rng.standard_normal((N, 2, 6))
    E = rng.standard_normal((N, 4, 6)) / np.sqrt(np.repeat(tau, 2))[None, :, None]
    theta = np.einsum("dk,nkj->ndj", W, Z) + E
    g = learner(RICH, latent=2, rank=2, rollouts=N, best=N, transform="none", max_passes=400, tol=1e-10,
                mode="consistent")
    g.tell(theta, np.ones(N))
    est_tau = G.tau_mean(g.post)
    assert est_tau == pytest.approx(tau, rel=0.25)
    Om = g.post.Omega
    for i, j in ((0, 1), (0, 0), (1, 1)):
        true = np.linalg.norm(W[2 * i:2 * i + 2] @ W[2 * j:2 * j + 2].T)
        est = np.linalg.norm(Om[2 * i:2 * i + 2] @ Om[2 * j:2 * j + 2].T)
        assert est == pytest.approx(true, rel=0.2), (i, j)


def test_equal_rewards_leave_the_mean_unbiased():
    rng = np.random.default_rng(9)
    shifts = []
    for seed in range(150):
        g = learner(seed=seed)
        g.post.M = np.full((4, 10), 0.2)
        theta = g.ask(rng)
        g.tell(theta, np.ones(20))
        shifts.append((g.mean() - 0.2) @ PAPER.phi[:, 0])
    shifts = np.array(shifts)
    se = shifts.std(axis=0, ddof=1) / np.sqrt(len(shifts))
    assert np.all(np.abs(shifts.mean(axis=0)) < 3 * se + 1e-12)


def test_deterministic_given_the_seed_and_state_round_trips():
    def run(seed, split=None):
        rng = np.random.default_rng(seed)
        g = learner(seed=seed)
        f = quadratic(PAPER, np.random.default_rng(42).standard_normal((4, 10)) * 0.2)
        for k in range(4):
            if split == k:
                state = json.loads(json.dumps(g.state()))
                g = learner(seed=999)  # a fresh object, other init
                g.load_state(state)
            theta = g.ask(rng)
            g.tell(theta, f(theta))
        return g.mean()

    assert np.array_equal(run(1), run(1))
    assert not np.array_equal(run(1), run(2))
    assert np.array_equal(run(1), run(1, split=2))


def test_learning_improves_a_synthetic_objective():
    rng = np.random.default_rng(10)
    target = rng.standard_normal((4, 10)) * 0.3
    f = quadratic(PAPER, target)
    for mode in ("consistent", "faithful"):
        g = learner(mode=mode)
        start = f(g.mean()[None])[0]
        for _ in range(10):
            theta = g.ask(rng)
            g.tell(theta, f(theta))
        assert f(g.mean()[None])[0] > start + 0.5 * abs(start), mode


def test_bad_input_raises_clear_errors():
    g = learner()
    theta = g.ask(np.random.default_rng(0))
    with pytest.raises(ValueError, match="theta: shape"):
        g.tell(theta[:, :3], np.ones(20))
    with pytest.raises(ValueError, match="rewards: shape"):
        g.tell(theta, np.ones(19))
    with pytest.raises(ValueError, match="NaN"):
        g.tell(theta, np.r_[np.ones(19), np.nan])
    with pytest.raises(ValueError, match="negative with transform 'none'"):
        learner(transform="none").tell(theta, np.r_[np.ones(19), -1.0])
    with pytest.raises(ValueError, match="mode"):
        GroupsConfig(mode="fast")
    with pytest.raises(ValueError, match="every joint"):
        GroupsConfig(groups=((0, 1), (1, 2, 3)))
    assert GroupsConfig(mode="faithful").factor == 1.5 and GroupsConfig(mode="consistent").factor == 1.0


def test_faithful_mode_samples_with_the_anti_convergence_factor():
    g = learner(mode="faithful")
    g.post.Omega = np.full((4, 3), 0.1)
    g.post.tau_shape[:] = 1.0
    g.post.tau_rate[:] = 1 / 30.0
    W, std = g.sampling()
    assert np.allclose(W, 0.15) and np.allclose(std, np.sqrt(1.5 / 30.0))
