"""PoWER, CMA-ES and random search: same interface, same parametrisation, resumable."""
import json

import numpy as np
import pytest

from learning.algos import ALGORITHMS, config_of, make_algorithm
from learning.baselines import Power, PowerConfig
from learning.policy import PeriodicPolicy
from learning.transforms import weights

POL = PeriodicPolicy()


def objective(theta):
    target = np.random.default_rng(42).standard_normal((4, 10)) * 0.2
    a = np.einsum("ndj,jt->ndt", theta, POL.phi)
    return -np.mean((a - np.einsum("dj,jt->dt", target, POL.phi)) ** 2, axis=(1, 2))


def test_power_update_is_the_reward_weighted_mean_of_offsets():
    rng = np.random.default_rng(0)
    p = Power(POL, PowerConfig(adapt_std=False))
    theta = p.ask(rng)
    r = objective(theta)
    p.tell(theta, r)
    best = np.argsort(-r)[:10]
    w = weights(r, "exp")[best]
    expected = np.einsum("n,ndj->dj", w, theta[best]) / w.sum()
    assert np.allclose(p.mean(), expected)


def test_power_reuses_the_best_rollouts_of_earlier_iterations():
    rng = np.random.default_rng(1)
    p = Power(POL)
    t1 = p.ask(rng)
    r1 = objective(t1)
    p.tell(t1, r1)
    t2 = p.ask(rng)
    r2 = np.full(20, r1.min() - 1.0)  # all new rollouts worse than every old one
    p.tell(t2, r2)
    assert np.allclose(np.sort(p.memory_rewards), np.sort(r1[np.argsort(-r1)[:10]]))


@pytest.mark.parametrize("name", ALGORITHMS)
def test_interface_shapes_and_improvement(name):
    rng = np.random.default_rng(2)
    alg = make_algorithm(name, POL, rng)
    start = objective(alg.mean()[None])[0]
    for _ in range(10):
        theta = alg.ask(rng)
        assert theta.shape == (20, 4, 10)
        alg.tell(theta, objective(theta))
    assert alg.mean().shape == (4, 10)
    assert objective(alg.mean()[None])[0] > start


@pytest.mark.parametrize("name", ALGORITHMS)
def test_state_round_trip_continues_identically(name):
    def run(split=None):
        rng = np.random.default_rng(3)
        alg = make_algorithm(name, POL, np.random.default_rng(4))
        for k in range(5):
            if k == split:
                state = json.loads(json.dumps(alg.state()))
                alg = make_algorithm(name, POL, np.random.default_rng(77))
                alg.load_state(state)
            theta = alg.ask(rng)
            alg.tell(theta, objective(theta))
        return alg.mean()

    assert np.array_equal(run(), run(split=3))


def test_cma_samples_come_from_the_run_seed_not_the_global_numpy_state():
    a = make_algorithm("cma", POL, np.random.default_rng(5))
    np.random.seed(123)
    x = a.ask(np.random.default_rng(0))
    b = make_algorithm("cma", POL, np.random.default_rng(5))
    np.random.seed(456)
    assert np.array_equal(x, b.ask(np.random.default_rng(0)))


def test_unknown_algorithm_and_options_are_refused():
    with pytest.raises(ValueError, match="must be one of groups, power, cma, random"):
        config_of("sgd")
    with pytest.raises(ValueError, match="unknown option"):
        config_of("power", {"learning_rate": 1.0})
    with pytest.raises(ValueError, match="theta: shape"):
        make_algorithm("random", POL, np.random.default_rng(0)).tell(np.zeros((3, 4, 9)), np.zeros(3))
