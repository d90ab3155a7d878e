"""GrouPS correctness (Luck et al., AAAI 2016; docs/references.md#learning); which learner wins belongs to the benchmarks."""
import json

import numpy as np
import pytest

from learning import group_factors as F
from learning.groups import GrouPS, GroupsConfig
from learning.objectives import quadratic
from learning.policy import PeriodicPolicy
from learning.transforms import elite

PAPER = PeriodicPolicy()
RICH = PeriodicPolicy(basis="harmonics", J=6)
MODES = ("consistent", "release")


def learner(policy=PAPER, seed=0, **kw):
    return GrouPS(policy, GroupsConfig(**kw), rng=np.random.default_rng(seed))


def exp_weights(r, h):
    """PI^BB weights written out: exp(-h (max - r) / (max - min))."""
    return np.exp(-h * (r.max() - r) / (r.max() - r.min()))


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("groups", [((0, 1), (2, 3)), ((0,), (1, 2, 3)), ((0,), (1,), (2,), (3,)), ((0, 1, 2, 3),)])
def test_shapes_for_mixed_group_sizes(groups, mode):
    g = learner(groups=groups, mode=mode)
    theta = g.ask(np.random.default_rng(1))
    assert theta.shape == (20, 4, 10)
    g.tell(theta, -np.sum(theta**2, axis=(1, 2)))
    assert g.mean().shape == (4, 10) and g.post.Omega.shape == (4, 3)
    assert g.post.Sigma_M.shape == (len(groups), 10, 10) and g.post.tau_shape.shape == (len(groups),)
    s = json.loads(json.dumps(g.state()))["summary"]
    assert np.shape(s["W"]) == (4, 3) and np.shape(s["alpha"]) == (len(groups), 3) and len(s["tau"]) == len(groups)
    assert len(s["exploration"]["coef_std"]) == 4 and len(s["exploration"]["action_std"]) == 4


@pytest.mark.parametrize("mode,factor", [("consistent", 1.0), ("release", 1.5)])
def test_sampler_covariance_matches_the_model_with_the_anti_convergence_factor(mode, factor):
    g = learner(RICH, mode=mode)
    rng = np.random.default_rng(3)
    theta = g.ask(rng)
    g.tell(theta, -np.sum(theta**2, axis=(1, 2)))  # after an update the factor applies
    g.post.Omega = rng.standard_normal((4, 3)) * 0.2
    g.post.tau_shape[:] = [1.0, 1.0]
    g.post.tau_rate[:] = [1 / 40.0, 1 / 10.0]
    theta = g.ask(rng, n=40000)
    t = 5
    a = theta @ RICH.phi[:, t]  # (n, 4)
    s_t = float(RICH.phi[:, t] @ RICH.phi[:, t])
    W = factor * g.post.Omega
    expected = s_t * (W @ W.T + factor * np.diag([1 / 40, 1 / 40, 1 / 10, 1 / 10]))
    cov = np.cov(a.T)
    assert np.allclose(cov, expected, atol=0.05 * np.abs(expected).max())
    # across groups the covariance is s_t W^(0) W^(1)^T: the shared latent couples them
    assert np.allclose(cov[:2, 2:], s_t * W[:2] @ W[2:].T, atol=0.05 * np.abs(expected).max())


@pytest.mark.parametrize("mode", MODES)
def test_the_first_population_has_the_common_spread(mode):
    g = learner(mode=mode, init_std=0.2)
    W, std = g.sampling()
    assert np.allclose(np.sum(W**2, axis=1) + std**2, 0.2**2)  # every coefficient's variance
    theta = g.ask(np.random.default_rng(0), n=20000)
    assert np.allclose(theta.std(axis=0), 0.2, rtol=0.03)


@pytest.mark.parametrize("mode", MODES)
def test_components_of_m_outside_the_basis_span_are_unchanged(mode):
    g = learner(mode=mode)
    rng = np.random.default_rng(4)
    g.post.M = rng.standard_normal((4, 10))
    u, _, _ = np.linalg.svd(PAPER.phi)
    null, span = u[:, 2:], u[:, :2]  # (J, 8) directions theta @ phi cannot see, (J, 2) the ones it can
    M0 = g.post.M.copy()
    theta = g.ask(rng)
    g.tell(theta, quadratic(PAPER, 4)(theta))
    assert np.allclose(g.mean() @ null, M0 @ null, atol=1e-9)
    assert not np.allclose(g.mean() @ span, M0 @ span, atol=1e-3)  # the visible part did move


@pytest.mark.parametrize("mode", MODES)
def test_scaling_and_permuting_rewards_leave_the_update_unchanged(mode):
    rng = np.random.default_rng(5)
    theta = learner().ask(rng)
    r = quadratic(PAPER, 5)(theta)
    for transform in ("exp", "shift", "rank"):
        a, b, c = (learner(mode=mode, transform=transform) for _ in range(3))
        a.tell(theta, r)
        b.tell(theta, 7.5 * r)
        perm = rng.permutation(len(r))
        c.tell(theta[perm], r[perm])
        assert np.allclose(a.mean(), b.mean(), atol=1e-9) and np.allclose(a.mean(), c.mean(), atol=1e-8)
    pos = r - r.min() + 1.0
    a, b = learner(mode=mode, transform="none"), learner(mode=mode, transform="none")
    a.tell(theta, pos)
    b.tell(theta, 3.0 * pos)
    assert np.allclose(a.mean(), b.mean(), atol=1e-9)


@pytest.mark.parametrize("data_seed", range(10))
@pytest.mark.parametrize("latent", [0, 3])
def test_the_mean_update_is_the_weighted_ridge_regression_of_the_elite(data_seed, latent):
    """Written from the formulas: the elite's PI^BB weights (h = 3 here), one weight per rollout
    spread over its steps, tau as the update ends (consistent mode: M comes after the exploration fit)."""
    rng = np.random.default_rng(data_seed)
    g = learner(RICH, latent=latent, exp_h=3.0)
    g.post.M = rng.normal(0.0, 0.1, (4, 6))
    M_old = g.post.M.copy()
    theta = g.ask(rng)
    r = quadratic(RICH, data_seed)(theta)
    g.tell(theta, r)
    idx = elite(r, 10)
    w = exp_weights(r, 3.0)[idx]
    c = (w / w.mean() * RICH.rank / RICH.T)[:, None] / np.sum(RICH.phi**2, axis=0)[None, :]  # (elite, T): rho / s_t
    A = np.einsum("ndj,jt->ndt", theta[idx], RICH.phi)
    Cphi = np.einsum("jt,nt,kt->jk", RICH.phi, c, RICH.phi)
    Sap = np.einsum("ndt,nt,jt->dj", A, c, RICH.phi)
    tau = F.tau_mean(g.post)
    for m, rows in enumerate(((0, 1), (2, 3))):
        prec = tau[m] * Cphi + np.eye(6) / g.config.sigma_m2
        rhs = tau[m] * Sap[list(rows)] + M_old[list(rows)] / g.config.sigma_m2
        assert np.allclose(g.post.M[list(rows)], np.linalg.solve(prec, rhs.T).T, rtol=1e-9, atol=1e-12)


def test_the_release_weights_sum_to_one_and_its_tau_stays_at_its_prior():
    g = learner(mode="release")
    rng = np.random.default_rng(11)
    f = quadratic(PAPER, 11)
    theta = g.ask(rng)
    X = g.data(theta, f(theta))
    assert X.rho_sum == pytest.approx(1.0)
    assert g.config.a_tau == 1000.0 and g.config.a_alpha == 1.0 and g.config.factor == 1.5
    assert g.config.b_alpha == pytest.approx(g.config.a_alpha / g.config.tau0)  # alpha's mean is tau_0
    for _ in range(4):
        theta = g.ask(rng)
        g.tell(theta, f(theta))
    assert F.tau_mean(g.post) == pytest.approx(g.config.tau0, rel=0.02)  # 1000 prior observations against 1


@pytest.mark.parametrize("rank", [1, 3])
def test_bound_never_decreases_across_inner_passes(rank):
    rng = np.random.default_rng(7)
    g = learner(groups=((0,), (1,), (2, 3)), rank=rank)
    assert g.config.low_rank == (rank == 1)  # 3 groups, K = 3: rank 1 constrains, rank 3 does not
    f = quadratic(PAPER, 7)
    for _ in range(3):
        theta = g.ask(rng)
        r = f(theta)
        X = g.data(theta, r)
        for fit in (lambda: F.infer_offsets(g.post, X, g.config.priors(), g.layout, 60, 0.0),
                    lambda: F.infer_joint(g.post, X, g.config.priors(), g.layout, 60, 0.0)):
            trace = np.array(fit()[1])
            assert len(trace) >= 20
            assert np.all(np.diff(trace) >= -1e-9 * np.abs(trace[1:])), np.diff(trace).min()
        g.tell(theta, r)


def test_group_factors_are_recovered_from_synthetic_data():
    rng = np.random.default_rng(8)
    W = np.array([[0.4, 0.0], [0.3, 0.1], [-0.35, 0.05], [0.25, -0.1]])  # a synergy spanning both groups
    tau = np.array([100.0, 400.0])
    N = 400
    Z = rng.standard_normal((N, 2, 6))
    E = rng.standard_normal((N, 4, 6)) / np.sqrt(np.repeat(tau, 2))[None, :, None]
    theta = np.einsum("dk,nkj->ndj", W, Z) + E
    g = learner(RICH, latent=2, rollouts=N, best=N, transform="none", max_passes=400, tol=1e-10, init_std=0.3)
    g.tell(theta, np.ones(N))
    assert F.tau_mean(g.post) == pytest.approx(tau, rel=0.25)
    Om = g.post.Omega
    for i, j in ((0, 1), (0, 0), (1, 1)):
        true = np.linalg.norm(W[2 * i:2 * i + 2] @ W[2 * j:2 * j + 2].T)
        est = np.linalg.norm(Om[2 * i:2 * i + 2] @ Om[2 * j:2 * j + 2].T)
        assert est == pytest.approx(true, rel=0.2), (i, j)


@pytest.mark.parametrize("mode", MODES)
def test_equal_rewards_leave_the_mean_unbiased(mode):
    rng = np.random.default_rng(9)
    shifts = []
    for seed in range(150):
        g = learner(seed=seed, mode=mode)
        g.post.M = np.full((4, 10), 0.2)
        theta = g.ask(rng)
        g.tell(theta, np.ones(20))
        shifts.append((g.mean() - 0.2) @ PAPER.phi[:, 0])
    shifts = np.array(shifts)
    se = shifts.std(axis=0, ddof=1) / np.sqrt(len(shifts))
    assert np.all(np.abs(shifts.mean(axis=0)) < 3 * se + 1e-12)


@pytest.mark.parametrize("mode", MODES)
def test_deterministic_given_the_seed_and_state_round_trips(mode):
    def run(seed, split=None):
        rng = np.random.default_rng(seed)
        g = learner(seed=seed, mode=mode)
        f = quadratic(PAPER, 42)
        for k in range(4):
            if split == k:
                state = json.loads(json.dumps(g.state()))
                g = learner(seed=999, mode=mode)  # a fresh object, other init
                g.load_state(state)
            theta = g.ask(rng)
            valid = np.arange(20) != 3 * k  # one invalid trial per iteration
            g.tell(theta, np.where(valid, f(theta), np.nan), valid)
        return g.mean()

    assert np.array_equal(run(1), run(1))
    assert not np.array_equal(run(1), run(2))
    assert np.array_equal(run(1), run(1, split=2))


@pytest.mark.parametrize("mode", MODES)
def test_learning_improves_a_synthetic_objective(mode):
    rng = np.random.default_rng(10)
    f = quadratic(PAPER, 10)
    g = learner(mode=mode)
    start = f(g.mean()[None])[0]
    for _ in range(10):
        theta = g.ask(rng)
        g.tell(theta, f(theta))
    assert f(g.mean()[None])[0] > start + 0.5 * abs(start)


@pytest.mark.parametrize("mode", MODES)
def test_invalid_trials_are_dropped_and_the_weights_renormalised(mode):
    f = quadratic(PAPER, 12)
    a, b, c = learner(mode=mode), learner(mode=mode), learner(mode=mode)
    theta = a.ask(np.random.default_rng(12))
    assert np.array_equal(b.ask(np.random.default_rng(12)), theta)
    r = f(theta)
    valid = np.ones(20, dtype=bool)
    valid[[2, 7, 11]] = False
    a.tell(theta, np.where(valid, r, np.nan), valid)
    b.tell(theta, np.where(valid, r, 1e6), valid)  # the rewards of invalid trials are ignored
    assert np.array_equal(a.mean(), b.mean()) and np.array_equal(a.post.Omega, b.post.Omega)
    if mode == "consistent":  # the same as telling the valid ones alone
        d = learner(mode=mode)
        d.tell(theta[valid], r[valid])
        assert np.allclose(a.mean(), d.mean(), atol=1e-12) and np.allclose(a.post.Omega, d.post.Omega, atol=1e-12)
    before = c.state()
    c.tell(theta, np.full(20, np.nan), np.zeros(20, dtype=bool))  # nothing valid: nothing learned
    assert np.array_equal(c.mean(), np.zeros((4, 10)))
    assert {k: v for k, v in c.state().items() if k not in ("told", "summary")} == \
        {k: v for k, v in before.items() if k not in ("told", "summary")}


def test_exploration_floor_keeps_the_noise_above_it():
    rng = np.random.default_rng(13)
    g = learner(floor=0.08)
    f = quadratic(PAPER, 13)
    for _ in range(8):
        theta = g.ask(rng)
        g.tell(theta, f(theta))
    _, std = g.sampling()
    assert np.all(std >= 0.08 - 1e-12)
    free = learner()
    rng = np.random.default_rng(13)
    for _ in range(8):
        theta = free.ask(rng)
        free.tell(theta, f(theta))
    assert np.any(free.sampling()[1] < 0.08)  # without the floor it shrinks below


def test_reused_rollouts_carry_their_importance_ratio():
    rng = np.random.default_rng(14)
    g = learner(reuse=5, best=10)
    f = quadratic(PAPER, 14)
    theta = g.ask(rng)
    r = f(theta)
    logp_then = g.sampler_logpdf(theta)
    g.tell(theta, r)
    keep = elite(r, 5)
    assert np.allclose(g.memory_logp, logp_then[keep]) and np.allclose(g.memory_rewards, r[keep])
    ratio = np.minimum(1.0, np.exp(g.sampler_logpdf(g.memory_theta) - g.memory_logp))
    assert np.all(ratio <= 1.0) and np.any(ratio < 1.0)
    theta2 = g.ask(rng)
    r2 = f(theta2)
    pool_t, pool_r = np.concatenate([theta2, g.memory_theta]), np.concatenate([r2, g.memory_rewards])
    X = g.data(pool_t, pool_r, np.concatenate([np.ones(20), ratio]))
    X_plain = g.data(pool_t, pool_r)
    assert not np.allclose(X.Sap, X_plain.Sap)  # the ratios enter the weights
    with pytest.raises(ValueError, match="reuse"):
        GroupsConfig(mode="release", reuse=3)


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
    with pytest.raises(ValueError, match="mode = 'fast'"):
        GroupsConfig(mode="fast")
    with pytest.raises(ValueError, match="renamed"):
        GroupsConfig(mode="faithful")
    with pytest.raises(ValueError, match="every joint"):
        GroupsConfig(groups=((0, 1), (1, 2, 3)))
    for bad in ({"init_std": 0.0}, {"latent": -1}, {"floor": -0.1}, {"best": 30}, {"anti_convergence": 0.5}):
        with pytest.raises(ValueError, match=f"{next(iter(bad))} = "):
            GroupsConfig(**bad)


# what tell() itself uses, each checked against an independent computation ----------------------------
def _told(g, theta, rewards, monkeypatch, valid=None):
    """The arguments tell() hands to GrouPS.data (the pool it learns from)."""
    seen = {}
    real = GrouPS.data

    def spy(self, theta, rewards, ratio=None, Z0=None):
        seen.update(theta=theta, rewards=rewards, ratio=ratio, Z0=Z0)
        return real(self, theta, rewards, ratio, Z0)

    monkeypatch.setattr(GrouPS, "data", spy)
    g.tell(theta, rewards, valid)
    monkeypatch.undo()
    return seen


def test_tell_weights_each_reused_rollout_by_its_importance_ratio_capped_at_one(monkeypatch):
    rng = np.random.default_rng(21)
    g = learner(reuse=4, best=10)
    f = quadratic(PAPER, 21)
    theta = g.ask(rng)
    g.tell(theta, f(theta))
    # the memory's densities under the sampler that drew it, set so that two ratios exceed 1 and two do not
    g.memory_logp = g.sampler_logpdf(g.memory_theta) + np.array([1.0, -1.0, 0.5, -0.5])
    theta2 = g.ask(rng)
    seen = _told(g, theta2, f(theta2), monkeypatch)
    # ratio = p_now / p_then, capped at 1 (fresh rollouts: 1)
    np.testing.assert_allclose(seen["ratio"], np.r_[np.ones(20), np.exp(-1.0), 1.0, np.exp(-0.5), 1.0])


def test_release_starts_its_inner_loop_at_the_latents_each_valid_rollout_was_drawn_with(monkeypatch):
    rng = np.random.default_rng(22)
    g = learner(mode="release", max_passes=1)
    f = quadratic(PAPER, 22)
    theta = g.ask(rng)
    Z = g._asked[1].copy()
    r = f(theta)
    valid = np.ones(20, dtype=bool)
    valid[3] = False  # the latents must follow the valid rollouts, not their positions in the batch
    P0 = g.post.copy()
    seen = _told(g, theta, r, monkeypatch, valid)
    np.testing.assert_array_equal(seen["Z0"], Z[valid])
    # one pass from the drawn latents, written out: M's update with q(z) at Z (no posterior variance)
    X = learner(mode="release").data(theta[valid], r[valid], Z0=Z[valid])
    L, pri = g.layout, g.config.priors()
    drawn = F.Latent.drawn(X)
    expected = P0.copy()
    F.m_step(expected, X, drawn, P0.M.copy(), pri, L)
    np.testing.assert_allclose(g.post.M, expected.M, rtol=1e-10, atol=1e-12)
    other = P0.copy()
    F.m_step(other, X, F.z_step(P0, X, L), P0.M.copy(), pri, L)
    assert not np.allclose(other.M, expected.M)  # starting from q(z) instead would be seen


def test_the_weighted_pca_restart_keeps_the_noise_floor_out_of_w():
    g = learner()
    f = quadratic(PAPER, 23)
    theta = g.ask(np.random.default_rng(23)) * 3.0
    X = g.data(theta, f(theta))
    P = g.post.copy()
    P.tau_shape, P.tau_rate = np.array([2.0, 3.0]), np.array([1.0, 1.0])
    F.restart_latent(P, X, g.config.priors(), g.layout)
    scale = np.sqrt(F.tau_mean(P))[g.layout.row_group]
    S = X.scatter(P.M)[0] * np.outer(scale, scale) / X.rho_sum
    lam = np.sort(np.linalg.eigvalsh(S))[::-1]
    Wt = scale[:, None] * P.Omega  # whitened W: its W W^T has the top eigenvalues minus the smallest
    got = np.sort(np.linalg.eigvalsh(Wt @ Wt.T))[::-1][:3]
    np.testing.assert_allclose(got, lam[:3] - lam[-1], rtol=1e-8, atol=1e-12)
    assert lam[-1] > 1e-6  # a floor there is to remove


def test_the_latent_precision_has_all_three_terms():
    rng = np.random.default_rng(24)
    g = learner(mode="release")
    f = quadratic(PAPER, 24)
    theta = g.ask(rng)
    X = g.data(theta, f(theta))
    P, L = g.post.copy(), g.layout
    P.Omega = rng.standard_normal(P.Omega.shape)
    A = rng.standard_normal((2, 3, 3))
    P.Sigma_W = A @ A.transpose(0, 2, 1) + 0.1 * np.eye(3)
    P.tau_shape, P.tau_rate = np.array([2.0, 5.0]), np.array([1.0, 2.0])
    Z = F.z_step(P, X, L)
    tau = P.tau_shape / P.tau_rate
    Lam = np.eye(3)
    for m, rows in enumerate(L.rows):  # Lam = I + sum_m tau_m (D_m Sigma_W^(m) + Omega^(m)T Omega^(m))
        Lam = Lam + tau[m] * (len(rows) * P.Sigma_W[m] + P.Omega[rows].T @ P.Omega[rows])
    np.testing.assert_allclose(Z.Lam_inv, np.linalg.inv(Lam), rtol=1e-10)


def test_the_release_inner_loop_stops_once_m_moves_less_than_its_tolerance():
    g = learner(mode="release")
    f = quadratic(PAPER, 25)
    theta = g.ask(np.random.default_rng(25))
    X = g.data(theta, f(theta), Z0=g._asked[1])
    P, trace = F.infer_joint(g.post, X, g.config.priors(), g.layout, 200, 0.01)
    n = len(trace)
    assert 1 < n < 200
    before, _ = F.infer_joint(g.post, X, g.config.priors(), g.layout, n - 1, 0.01)
    assert np.sum(np.linalg.norm(P.M - before.M, axis=1)) < 0.01  # the last pass moved M by less than m_tol
    earlier, _ = F.infer_joint(g.post, X, g.config.priors(), g.layout, n - 2, 0.01) if n > 2 else (g.post, None)
    assert np.sum(np.linalg.norm(before.M - earlier.M, axis=1)) >= 0.01  # the one before did not


def test_the_consistent_inner_loop_stops_once_the_bound_settles():
    g = learner()
    f = quadratic(PAPER, 26)
    theta = g.ask(np.random.default_rng(26))
    X = g.data(theta, f(theta))
    tol = 1e-3
    _, trace = F.infer_offsets(g.post, X, g.config.priors(), g.layout, 500, tol)
    assert 1 < len(trace) < 500
    rel = [abs(b - a) / max(1.0, abs(b)) for a, b in zip(trace, trace[1:])]
    assert rel[-1] <= tol and all(r > tol for r in rel[:-1])  # it stops at the first settled pass, not later


def test_the_drawn_latents_enter_as_their_weighted_sums_over_every_rollout_and_step():
    rng = np.random.default_rng(27)
    N, D, K, J, T = 5, 4, 3, PAPER.J, PAPER.T
    A, rho, Z0 = rng.standard_normal((N, D, T)), rng.uniform(0.1, 1.0, (N, T)), rng.standard_normal((N, K, J))
    X = F.Data.from_rollouts(A, rho, PAPER.phi, Z0)
    c = rho / np.sum(PAPER.phi**2, axis=0)[None, :]
    Szz, Saz, Spz = np.zeros((K, K)), np.zeros((D, K)), np.zeros((J, K))
    for n in range(N):  # z0_nt = Z_n phi_t, each (rollout, step) pair weighted by c_nt
        for t in range(T):
            z = Z0[n] @ PAPER.phi[:, t]
            Szz += c[n, t] * np.outer(z, z)
            Saz += c[n, t] * np.outer(A[n, :, t], z)
            Spz += c[n, t] * np.outer(PAPER.phi[:, t], z)
    drawn = F.Latent.drawn(X)
    for got, want in zip((drawn.Sz, drawn.Saz, drawn.Spz), (Szz, Saz, Spz)):
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(drawn.Lam_inv, np.zeros((K, K)))  # no posterior variance at the drawn latents


@pytest.mark.parametrize("mode", MODES)
def test_tell_runs_its_inner_loop_to_the_stop_rule_of_its_mode(mode):
    g = learner(mode=mode)
    f = quadratic(PAPER, 28)
    theta = g.ask(np.random.default_rng(28))
    Z, r, P0, cfg = g._asked[1].copy(), f(theta), g.post.copy(), g.config
    g.tell(theta, r)
    if mode == "release":  # until M moves by less than 0.01 in total
        _, trace = F.infer_joint(P0, g.data(theta, r, Z0=Z), cfg.priors(), g.layout, cfg.max_passes, 0.01)
    else:  # until the bound changes by less than cfg.tol
        _, trace = F.infer_offsets(P0, g.data(theta, r), cfg.priors(), g.layout, cfg.max_passes, cfg.tol)
    assert 1 < len(trace) < cfg.max_passes  # the stop rule, not the pass limit, ends it
    np.testing.assert_allclose(g.last_trace, trace, rtol=1e-10)
