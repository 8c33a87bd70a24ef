"""The Gymnasium environment: API conformance, determinism, and that it never leaks truth."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import roadbench  # noqa: F401  (registers the env)
from roadbench import ENV_ID, make_task
from roadbench.env import RoadProfileEnv
from roadbench.scenarios.cache import DriveCache

SCEN = "C-v25-n10-u8-s0"  # short episode: 1600 samples


@pytest.fixture
def cache(tmp_path_factory):
    return DriveCache(tmp_path_factory.getbasetemp() / "envcache")


def test_registered_idempotently():
    roadbench._register_env()
    assert ENV_ID in gym.registry


@pytest.mark.parametrize("chunk", [400, 700, None])  # divides the window, does not, all
def test_check_env_passes(cache, chunk):
    """gymnasium's own checker, determinism of step infos included (NaN padding of
    ``info["t"]`` failed it: NaN never compares equal)."""
    env = gym.make(ENV_ID, scenario=SCEN, chunk=chunk, cache=cache)
    check_env(env.unwrapped, skip_render_check=True)


def test_check_env_passes_v1():
    env = gym.make("roadbench/RoadProfile-v1", pool="train", chunk=100, history=200)
    check_env(env.unwrapped, skip_render_check=True)


def test_episode_reward_is_minus_mse_in_mm2_and_terminates(cache):
    env = RoadProfileEnv(SCEN, chunk=None, reveal_truth=True, cache=cache)
    obs, info = env.reset(seed=0)
    truth = info["truth"]["profile"]
    action = truth + 1e-3  # 1 mm off everywhere
    obs, r, term, trunc, info = env.step(action)
    assert term and not trunc
    assert r == pytest.approx(-1.0, rel=1e-9)


def test_same_seed_same_episode_random_scenarios(cache):
    a = RoadProfileEnv(chunk=128, cache=cache)
    b = RoadProfileEnv(chunk=128, cache=cache)
    oa, ia = a.reset(seed=11)
    ob, ib = b.reset(seed=11)
    assert ia["scenario_id"] == ib["scenario_id"]
    for k in oa:
        np.testing.assert_array_equal(oa[k], ob[k])
    oc, ic = a.reset(seed=12)
    assert ic["scenario_id"] != ia["scenario_id"]


def _contains(haystack, needles, rtol=1e-9):
    """True if any array/number in a nested structure equals a needle value."""
    if isinstance(haystack, dict):
        return any(_contains(v, needles, rtol) for v in haystack.values())
    if isinstance(haystack, list | tuple):
        return any(_contains(v, needles, rtol) for v in haystack)
    try:
        a = np.asarray(haystack, dtype=float)
    except (TypeError, ValueError):
        return False
    for arr in (a.ravel(order="C"), a.ravel(order="F")):  # rows and columns of 2-D data
        for n in needles:
            n = np.asarray(n, float).ravel()
            starts = np.flatnonzero(np.isclose(arr, n[0], rtol=rtol, atol=0))
            for i in starts:  # a run of the hidden series starting anywhere
                if i + n.size <= arr.size and np.allclose(arr[i:i + n.size], n, rtol=rtol,
                                                          atol=0):
                    return True
    return False


def test_no_hidden_value_in_obs_info_or_task(cache):
    task, truth = make_task(SCEN, cache)
    params = list(truth.parameters.values())
    profile = [truth.profile[:64, 0], truth.profile[100:164, 1]]
    states = [truth.states[:64, 4]]
    env = RoadProfileEnv(SCEN, chunk=200, cache=cache)
    obs, info = env.reset(seed=0)
    seen = [obs, info]
    done = False
    while not done:
        obs, _, done, _, info = env.step(np.zeros((200, 2)))
        seen += [obs, info]
    fields = [getattr(task, f) for f in task.__dataclass_fields__]
    fields += [task.measurements.to_numpy(), task.record.to_numpy()]
    for blob in (seen, fields):
        assert not _contains(blob, params)
        assert not _contains(blob, profile)
        assert not _contains(blob, states)
    # the check can fail: the truth-revealing env does contain them
    env_t = RoadProfileEnv(SCEN, chunk=200, reveal_truth=True, cache=cache)
    _, info_t = env_t.reset(seed=0)
    assert _contains(info_t, params) and _contains(info_t, [truth.profile[:64, 0]])


def test_env_and_task_carry_identical_data(cache):
    task, _ = make_task(SCEN, cache)
    env = RoadProfileEnv(SCEN, chunk=None, cache=cache)
    obs, info = env.reset(seed=0)
    for c in task.channels:
        np.testing.assert_array_equal(obs[c], task.measurements[c].to_numpy())
    np.testing.assert_array_equal(info["task"]["x0_mean"], task.x0_mean)


@pytest.mark.parametrize("vector", ["sync", "async"])
def test_vector_env_of_four(vector, cache):
    fns = [lambda i=i: RoadProfileEnv(SCEN, chunk=400, cache=cache) for i in range(4)]
    venv = (gym.vector.SyncVectorEnv if vector == "sync" else gym.vector.AsyncVectorEnv)(fns)
    obs, info = venv.reset(seed=0)
    assert obs["acc_body"].shape == (4, 400)
    obs, r, term, trunc, info = venv.step(np.zeros((4, 400, 2)))
    assert r.shape == (4,) and np.all(r < 0)
    np.testing.assert_allclose(r, r[0])  # same scenario, same action: same reward
    venv.close()


def test_render_rgb_array(cache):
    env = RoadProfileEnv(SCEN, chunk=400, render_mode="rgb_array", cache=cache)
    env.reset(seed=0)
    env.step(np.zeros((400, 2)))
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.shape[0] > 100 and img.std() > 5  # a picture, not a blank


def test_whole_window_needs_fixed_scenario():
    with pytest.raises(ValueError, match="fixed scenario"):
        RoadProfileEnv(chunk=None)
