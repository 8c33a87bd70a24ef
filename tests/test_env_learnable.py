"""RoadProfile-v1 (normalised spaces, leaderboard-matched reward), scenario pools, the memory
cache, vector envs with random scenarios, and the errors of both env versions."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import roadbench
from roadbench import ENV_ID, ENV_ID_LEARNABLE, make_task
from roadbench.bench.running.estimator import Estimate
from roadbench.bench.running.scoring import score
from roadbench.env import (
    ACTION_SCALE,
    OBS_SCALE,
    SPLIT_SEEDS,
    LearnableRoadEnv,
    RoadProfileEnv,
    ScenarioPool,
    TaskLRU,
)
from roadbench.scenarios.cache import DriveCache

SCEN = "C-v25-n10-u8-s0"  # short episode: 3200 samples
POOL = ScenarioPool(classes=("C",), speeds=(25.0,), noise_pct=(0.0, 10.0), seeds=(0, 1))


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return DriveCache(tmp_path_factory.getbasetemp() / "envcache")


def _run(env, policy, seed=0):
    """Rewards of one episode under ``policy(obs, env)``."""
    obs, info = env.reset(seed=seed)
    rewards, done = [], False
    while not done:
        obs, r, done, trunc, info = env.step(policy(obs, env))
        rewards.append(r)
    return np.array(rewards)


def _truth_policy(env):
    """The true profile of the coming chunk (padded with zeros), in action units."""
    i0 = env._pos
    z = env.episode.z[i0:i0 + env.chunk] / ACTION_SCALE
    return np.vstack([z, np.zeros((env.chunk - len(z), 2))]).astype(np.float32)


def test_registered_and_check_env_without_warnings(cache):
    roadbench._register_env()
    assert ENV_ID_LEARNABLE in gym.registry and ENV_ID in gym.registry
    env = gym.make(ENV_ID_LEARNABLE, pool=POOL, chunk=100, history=50, cache=cache)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not [str(w.message) for w in caught]
    assert env.observation_space["y"].dtype == np.float32
    assert env.action_space.dtype == np.float32
    assert (env.action_space.low == -1).all() and (env.action_space.high == 1).all()


def test_zeros_policy_scores_0_and_truth_scores_1(cache):
    env = LearnableRoadEnv(SCEN, chunk=300, cache=cache)
    zeros = _run(env, lambda o, e: np.zeros((300, 2), np.float32))
    np.testing.assert_allclose(zeros, 0.0, atol=1e-12)  # every step, not only the sum
    perfect = _run(env, lambda o, e: _truth_policy(e))
    assert perfect.sum() == pytest.approx(1.0, abs=1e-9)
    # an offset does not matter (the leaderboard removes the mean): still 1
    offset = _run(env, lambda o, e: _truth_policy(e) + np.float32(0.1))
    assert offset.sum() == pytest.approx(1.0, abs=1e-6)


def test_return_is_one_minus_mean_free_error_of_the_leaderboard(cache):
    """The sum of the rewards against scoring.score's per-wheel mean-free RMSE."""
    env = LearnableRoadEnv(SCEN, chunk=300, cache=cache)
    rng = np.random.default_rng(5)
    rewards = _run(env, lambda o, e: (0.6 * _truth_policy(e) + rng.normal(0, 0.05, (300, 2))
                                      ).astype(np.float32))
    task, truth = make_task(SCEN, cache)
    cols = score(task, truth, Estimate(profile=env.estimate,
                                       parameters=dict(truth.parameters)))
    zc = truth.profile - truth.profile.mean(axis=0)
    sse = task.n_samples * (cols["rmse_front_m"] ** 2 + cols["rmse_rear_m"] ** 2)
    assert rewards.sum() == pytest.approx(1.0 - sse / np.sum(zc**2), rel=1e-9)
    assert rewards.sum() == pytest.approx(env.episode_return(), rel=1e-12)
    assert 0.0 < rewards.sum() < 1.0


def test_padded_chunk_counts_only_its_valid_samples(cache):
    """The return does not depend on the chunk size, nor on the padding's values."""
    n = make_task(SCEN, cache)[0].n_samples
    rng = np.random.default_rng(2)
    series = rng.uniform(-0.3, 0.3, (n, 2))
    returns = []
    for chunk, pad in ((100, 0.0), (333, 0.0), (333, 0.9)):
        assert n % chunk or chunk == 100
        env = LearnableRoadEnv(SCEN, chunk=chunk, cache=cache)

        def policy(o, e, chunk=chunk, pad=pad):
            a = np.full((chunk, 2), pad, np.float32)
            part = series[e._pos:e._pos + chunk]
            a[: len(part)] = part
            return a

        returns.append(_run(env, policy).sum())
    np.testing.assert_allclose(returns, returns[0], rtol=1e-9)


def test_observation_is_the_scaled_measurements_with_history_and_mask(cache):
    task, _ = make_task(SCEN, cache)
    env = LearnableRoadEnv(SCEN, chunk=300, history=150, cache=cache)
    obs, _ = env.reset(seed=0)
    obs["y"] = obs["y"].reshape(450, len(env.channels))  # samples × channels
    assert obs["mask"][:150].sum() == 0 and obs["mask"][150:].all()  # nothing before start
    y = task.y(list(env.channels)) / np.array([OBS_SCALE[c] for c in env.channels])
    np.testing.assert_allclose(obs["y"][150:], y[:300], rtol=1e-6)
    obs, *_ = env.step(np.zeros((300, 2), np.float32))
    obs["y"] = obs["y"].reshape(450, len(env.channels))
    np.testing.assert_allclose(obs["y"], y[150:600], rtol=1e-6)  # 150 past + 300 now
    assert obs["mask"].all()
    while True:
        obs, _, done, _, info = env.step(np.zeros((300, 2), np.float32))
        if done:
            break
        last_valid = int(obs["mask"].sum())
    assert last_valid == 150 + task.n_samples % 300  # the padded last chunk is marked
    assert not obs["y"].reshape(450, -1)[obs["mask"] == 0].any()


def test_pool_splits_are_disjoint_and_draws_reproducible():
    seeds = {name: set(ScenarioPool.split(name).seeds) for name in SPLIT_SEEDS}
    assert not seeds["train"] & seeds["test"] and not seeds["train"] & seeds["validation"]
    assert not seeds["validation"] & seeds["test"]
    assert all(s >= 10 for v in seeds.values() for s in v)  # never a public suite seed
    pool = ScenarioPool.split("train")
    a = [pool.draw(np.random.default_rng(3)).id for _ in range(3)]
    assert len(set(a)) == 1
    draws = {pool.draw(np.random.default_rng(i)).id for i in range(200)}
    assert len(draws) > 100
    assert draws <= {s.id for s in pool.scenarios()}
    assert pool.size == 3 * 3 * 3 * 16 and pool.n_drives == 3 * 3 * 16
    with pytest.raises(ValueError, match="unknown split"):
        ScenarioPool.split("dev")
    with pytest.raises(ValueError, match="road class"):
        ScenarioPool(classes=("Z",))


def test_memory_cache_is_bounded():
    lru = TaskLRU(2)
    made = []
    for key in ("a", "b", "a", "c", "b"):
        lru.get_or_make(key, lambda key=key: made.append(key) or np.zeros(1000))
    assert len(lru) == 2 and made == ["a", "b", "c", "b"]  # "b" was evicted by "c"
    assert lru.hits == 1 and lru.misses == 4 and lru.nbytes() == 2 * 8000


def test_random_resets_are_seeded_and_cached(cache):
    a = LearnableRoadEnv(pool=POOL, cache=cache, memory_cache=8)
    b = LearnableRoadEnv(pool=POOL, cache=cache, memory_cache=8)
    ids = [a.reset(seed=s)[1]["scenario_id"] for s in range(12)]
    assert ids == [b.reset(seed=s)[1]["scenario_id"] for s in range(12)]
    assert len(set(ids)) > 1 and len(a.memory) <= POOL.size
    assert a.memory.misses == len(set(ids))  # every scenario simulated (loaded) once


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_env_of_eight_random_scenarios(mode, cache):
    for s in POOL.scenarios():
        make_task(s, cache)  # warm the disk cache once for the 8 workers
    venv = gym.make_vec(ENV_ID_LEARNABLE, num_envs=8, vectorization_mode=mode,
                        pool=POOL, chunk=200, cache=cache)
    obs, info = venv.reset(seed=0)
    assert obs["y"].shape == (8, 200 * 8) and obs["y"].dtype == np.float32
    episodes = 0
    for _ in range(60):  # 3200 samples / 200: 16 steps an episode, several autoresets
        obs, r, term, trunc, info = venv.step(np.zeros((8, 200, 2), np.float32))
        assert r.shape == (8,) and np.all(np.isfinite(r))
        assert info["n_valid"].shape == (8,)
        episodes += int(term.sum())
    assert episodes >= 8 * 3
    venv.close()


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_env_of_eight_1000_steps(mode, cache):
    venv = gym.make_vec(ENV_ID_LEARNABLE, num_envs=8, vectorization_mode=mode,
                        pool=POOL, chunk=100, cache=cache)
    venv.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(1000):
        obs, r, term, trunc, info = venv.step(rng.uniform(-1, 1, (8, 100, 2)).astype(np.float32))
        assert np.all(np.isfinite(r))
    venv.close()


@pytest.mark.slow
def test_v0_vector_env_with_random_scenarios():
    """The crash of issue 18: info["t"] changed length on the last chunk."""
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", chunk=1000)
    venv.reset(seed=0)
    for _ in range(40):
        obs, r, term, trunc, info = venv.step(np.zeros((2, 1000, 2)))
        assert info["t"].shape == (2, 1000)
    venv.close()


# ---------------------------------------------------------------------- errors, both envs
def _envs(cache):
    return [RoadProfileEnv(SCEN, chunk=400, cache=cache),
            LearnableRoadEnv(SCEN, chunk=400, cache=cache)]


def test_step_before_reset_raises(cache):
    for env in _envs(cache):
        with pytest.raises(RuntimeError, match="reset"):
            env.step(np.zeros((400, 2)))


def test_step_after_the_end_raises(cache):
    for env in _envs(cache):
        env.reset(seed=0)
        done = False
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # and no numpy warning on the way
            while not done:
                _, r, done, _, _ = env.step(np.zeros((400, 2)))
                assert np.isfinite(r)
        with pytest.raises(RuntimeError, match="ended"):
            env.step(np.zeros((400, 2)))
        env.reset(seed=0)  # a reset starts again
        env.step(np.zeros((400, 2)))


def test_nan_or_misshapen_action_raises(cache):
    for env in _envs(cache):
        env.reset(seed=0)
        a = np.zeros((400, 2))
        a[7, 1] = np.nan
        with pytest.raises(ValueError, match="NaN"):
            env.step(a)
        with pytest.raises(ValueError, match="shape"):
            env.step(np.zeros((399, 2)))


def test_out_of_bounds_action_is_clipped_and_counted(cache):
    for env in _envs(cache):
        bound = env.action_space.high.flat[0]
        env.reset(seed=0)
        a = np.full((400, 2), 0.5 * bound)
        a[:10] = 3 * bound
        _, r_out, _, _, info = env.step(a)
        assert info["action_clipped"] == 20 and env.action_clipped == 20
        env.reset(seed=0)
        a[:10] = bound
        _, r_in, _, _, info = env.step(a)
        assert r_out == r_in and info["action_clipped"] == 0


def test_v0_info_has_a_fixed_shape_on_the_last_chunk(cache):
    env = RoadProfileEnv(SCEN, chunk=700, cache=cache)  # 3200 = 4 × 700 + 400
    _, info = env.reset(seed=0)
    infos = [info]
    for _ in range(4):
        infos.append(env.step(np.zeros((700, 2)))[4])
    assert {i["t"].shape for i in infos} == {(700,)}
    t, dt = infos[-1]["t"], env.task.dt
    np.testing.assert_array_equal(t[:400], env.task.measurements["t"].to_numpy()[2800:])
    np.testing.assert_allclose(np.diff(t), dt, rtol=1e-9)  # the grid continues past the end
    assert [i["n_valid"] for i in infos] == [700] * 5


def test_v0_random_scenarios_stay_off_disk(tmp_path, monkeypatch):
    monkeypatch.setenv("ROADBENCH_CACHE", str(tmp_path))
    env = RoadProfileEnv(chunk=500)
    assert env.cache is None  # a random scenario's drive lives in the memory LRU only
    assert RoadProfileEnv(SCEN, chunk=500).cache.directory == tmp_path


@pytest.mark.slow
def test_random_run_of_10000_steps_stays_under_the_cache_budget(tmp_path, monkeypatch):
    """10 000 random-scenario steps: nothing written to disk, the memory cache holds at most
    one compact episode per scenario of the pool (measured: README, "Learning")."""
    import resource

    monkeypatch.setenv("ROADBENCH_CACHE", str(tmp_path))
    pool = ScenarioPool.split("train", n_seeds=4, classes=("A", "B", "C"), speeds=(25.0,))
    env = LearnableRoadEnv(pool=pool, chunk=100)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(10_000):
        _, _, done, _, _ = env.step(rng.uniform(-1, 1, (100, 2)).astype(np.float32))
        if done:
            env.reset()
    assert not list(tmp_path.iterdir())  # no disk cache in random mode
    assert len(env.memory) <= pool.size and env.memory.misses == len(env.memory)
    per_episode = env.memory.nbytes() / len(env.memory)
    # 3200 samples: 8 float32 channels, 2 float64 wheels, float64 t, the prior (8 + 64)
    assert per_episode == pytest.approx(3200 * (8 * 4 + 2 * 8 + 8) + 72 * 8, rel=0.01)
    print(f"episodes cached {len(env.memory)}, {env.memory.nbytes() / 1e6:.1f} MB, "
          f"hits {env.memory.hits}, misses {env.memory.misses}, "
          f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")
