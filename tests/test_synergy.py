"""ARD and the latent synergy: the updates as written in Luck et al. (AAAI 2016, Sec. 4), a planted factor found and an
absent one pruned, and learning that explores along a planted cross-joint synergy."""
import numpy as np

from learning import group_factors as F
from learning.groups import GrouPS, GroupsConfig
from learning.objectives import SYNERGY, bowl, principal_angle, random_angle, synergy
from learning.policy import PeriodicPolicy

PAPER = PeriodicPolicy()
RICH = PeriodicPolicy(basis="harmonics", J=6)


def posterior(rng, G=2, K=3):
    g = GrouPS(PAPER, GroupsConfig(groups=((0, 1), (2, 3)) if G == 2 else ((0,), (1,), (2, 3)), latent=K))
    P = g.post.copy()
    P.Omega = rng.normal(0.0, 0.1, P.Omega.shape)
    A = rng.normal(0.0, 0.01, (G, K, K))
    P.Sigma_W = A @ A.transpose(0, 2, 1) + 1e-4 * np.eye(K)
    return g, P


def test_alpha_posterior_is_the_ard_update():
    rng = np.random.default_rng(0)
    g, P = posterior(rng)
    pri = g.config.priors()
    F.alpha_step(P, pri, g.layout)
    for m, rows in enumerate(((0, 1), (2, 3))):
        energy = np.sum(P.Omega[list(rows)] ** 2, axis=0) + len(rows) * np.diag(P.Sigma_W[m])
        assert np.allclose(P.alpha_shape[m], pri.a_alpha + len(rows) / 2)
        assert np.allclose(P.alpha_rate[m], pri.b_alpha + energy / 2)


def test_w_posterior_is_shrunk_by_alpha():
    rng = np.random.default_rng(1)
    g, P = posterior(rng)
    theta = g.ask(rng)
    X = g.data(theta, -np.sum(theta**2, axis=(1, 2)))
    Z = F.z_step(P, X, g.layout)
    alpha = rng.uniform(10.0, 1000.0, (2, 3))
    F.w_step(P, X, Z, g.layout, alpha)
    tau = F.tau_mean(P)
    Srz = Z.Saz - P.M @ Z.Spz
    for m, rows in enumerate(((0, 1), (2, 3))):
        Sigma = np.linalg.inv(tau[m] * (Z.Sz + X.rho_sum * Z.Lam_inv) + np.diag(alpha[m]))
        assert np.allclose(P.Sigma_W[m], Sigma)
        assert np.allclose(P.Omega[list(rows)], tau[m] * Srz[list(rows)] @ Sigma)


def test_low_rank_alpha_ascends_its_objective():
    rng = np.random.default_rng(2)
    g, P = posterior(rng, G=3)
    pri = g.config.priors()
    assert pri.low_rank  # three groups, three columns, rank 1
    values = [F.low_rank_objective(P, pri, g.layout)]
    for _ in range(30):
        F.alpha_step(P, pri, g.layout)
        values.append(F.low_rank_objective(P, pri, g.layout))
    assert np.all(np.diff(values) >= -1e-9) and values[-1] > values[0]
    assert abs(values[-1] - values[-2]) < 1e-6 * abs(values[-1])  # at a stationary point
    assert not GroupsConfig(rank=1).low_rank  # two groups: rank 1 plus offsets is any alpha matrix


def factor_share(seed, ratio, evidence=1.0):
    """Share of the exploration W takes in a fit to data with one planted factor of variance
    (ratio - 1) times the noise along SYNERGY (ratio 1: no factor); N = 20 rollouts, rank 6."""
    rng = np.random.default_rng(seed)
    Z = rng.standard_normal((20, 1, 6))
    theta = 0.1 * (np.einsum("d,nkj->ndj", SYNERGY * np.sqrt(ratio - 1.0), Z) + rng.standard_normal((20, 4, 6)))
    g = GrouPS(RICH, GroupsConfig(init_std=0.1, rollouts=20, best=20, transform="none"))
    X = g.data(theta, np.ones(20))
    X = F.Data(X.Saa * evidence, X.Sap * evidence, X.Cphi * evidence, X.rho_sum * evidence, X.rho_log_s * evidence)
    P, _ = F.infer_offsets(g.post, X, g.config.priors(), g.layout, 200, 1e-6)
    w2, noise = np.sum(P.Omega**2), np.sum(1.0 / F.tau_mean(P)[g.layout.row_group])
    return w2 / (w2 + noise), principal_angle(P.Omega, SYNERGY)


def test_ard_finds_a_planted_factor_and_prunes_an_absent_one():
    planted = np.array([factor_share(s, 4.0) for s in range(12)])
    assert np.all(planted[:, 0] > 0.2) and np.all(planted[:, 1] < 20.0)  # true share 3 / 7 = 0.43
    absent = np.array([factor_share(s, 1.0)[0] for s in range(12)])
    assert np.all(absent < 0.1) and np.median(absent) < 0.01
    # counting every step once claims T / rank = 10 times the evidence: ARD keeps what noise made
    overcounted = np.array([factor_share(s, 1.0, evidence=10.0)[0] for s in range(12)])
    assert np.median(overcounted) > 0.1


def run(objective, seeds=10, iterations=3):
    shares, angles = [], []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        g = GrouPS(PAPER, GroupsConfig(), rng=rng)
        f = objective(seed)
        for _ in range(iterations):
            theta = g.ask(rng)
            g.tell(theta, f(theta))
        shares.append(g.exploration()["latent_share"])
        angles.append(principal_angle(g.sampling()[0], SYNERGY))
    return np.array(shares), np.array(angles)


def test_exploration_follows_a_planted_cross_joint_synergy():
    shares, angles = run(lambda seed: synergy(PAPER, seed))
    baseline = np.median(random_angle(4, np.random.default_rng(0)))  # 66 degrees in R^4
    assert np.median(angles) < 30.0 < baseline - 20.0
    assert np.median(shares) > 0.25  # W carries a quarter or more of the exploration variance


def test_without_a_synergy_ard_prunes():
    shares, _ = run(lambda seed: bowl(PAPER))
    assert np.median(shares) < 0.02 and np.mean(shares < 0.05) >= 0.7
