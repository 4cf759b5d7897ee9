"""The lab as Gymnasium environments: the standard checks, seeding that reproduces
episodes, the learning loop's own episodes, the vector env against SyncVectorEnv,
the sonar observation, both engines and the renderings."""

import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from gymnasium.vector import AutoresetMode

import hfdlab.sim.gym as lab_gym
from hfdlab.core.demonstrations import teacher_demonstration
from hfdlab.core.learning import _choose_reference, run_episodes
from hfdlab.core.params import Params
from hfdlab.sim.reference import ReferenceEngine
from hfdlab.sim.rng import SplitMix64, derive_seed, seed_state
from tests.conftest import ROOM, make_lab

IDS = (lab_gym.ENV_ID, lab_gym.SONAR_ENV_ID)


def episode(env, seed, policy, limit=400):
    """Everything one episode returns, from reset(seed) under a fixed policy."""
    obs, info = env.reset(seed=seed)
    out = [(obs, info)]
    for t in range(limit):
        step = env.step(policy(t, obs))
        out.append(step)
        obs = step[0]
        if step[2] or step[3]:
            break
    return out


def cyclic(t, obs):
    """A fixed policy that depends on the observation and the time: mostly forward."""
    return 0 if t % 5 else (int(np.sum(obs)) + t) % 3


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("engine", ["fast", "physics"])
def test_gymnasium_env_checker_passes_without_a_warning(env_id, engine):
    env = gym.make(env_id, engine=engine)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)  # also makes one per render mode and checks its frames
    assert env.unwrapped.get_action_meanings() == ["FORWARD", "TURN_CW", "TURN_CCW"]
    assert env.spec.max_episode_steps == Params().max_steps == lab_gym.MAX_EPISODE_STEPS


@pytest.mark.parametrize("env_id", IDS)
def test_the_same_seed_gives_the_same_episodes_and_another_seed_others(env_id):
    env = gym.make(env_id)
    first = [episode(env, 11, cyclic)] + [episode(env, None, cyclic) for _ in range(2)]
    again = [episode(env, 11, cyclic)] + [episode(env, None, cyclic) for _ in range(2)]
    assert data_equivalence(first, again, exact=True)
    other = episode(env, 12, cyclic)
    assert not data_equivalence(first[0][0], other[0], exact=True)
    rewards = [step[1] for ep in first for step in ep[1:]]
    assert set(rewards) <= {-1.0, -50.0, 1000.0} and -50.0 in rewards


def test_an_agent_on_the_env_meets_the_learning_loops_episodes_exactly(lab):
    """Q-learning written against the Gymnasium API, with the experiment's streams,
    reproduces the compiled learning loop: steps, returns, back-offs, robot seconds,
    truncations and the Q table, bit for bit."""
    p = Params(max_steps=1_000)
    start_seed, explore_seed = derive_seed(4, 0, 1), derive_seed(4, 0, 2)
    episodes = 4
    q_loop = np.zeros((lab.n_states, 3))
    h = np.zeros_like(q_loop)
    records = np.zeros((episodes, 5))
    run_episodes(lab.world, q_loop, h, 1.0, p.alpha, p.gamma, p.epsilon, p.max_steps, episodes,
                 seed_state(start_seed), seed_state(explore_seed), records, np.zeros((0, 3)),
                 np.zeros(1, dtype=np.int64))  # fmt: skip

    env = gym.make(lab_gym.ENV_ID, max_episode_steps=p.max_steps)
    q = np.zeros_like(q_loop)
    explore = SplitMix64(explore_seed)
    mine = []
    for e in range(episodes):
        s, _ = env.reset(seed=start_seed if e == 0 else None)
        steps, total, backoffs, seconds = 0, 0.0, 0, 0.0
        while True:
            a = _choose_reference(q, h, 1.0, s, p.epsilon, explore)
            s2, r, terminated, truncated, info = env.step(a)
            future = 0.0 if terminated else q[s2].max()
            q[s, a] += p.alpha * (r + p.gamma * future - q[s, a])
            s, steps, total = s2, steps + 1, total + r
            backoffs += info["backed_off"]
            seconds += info["robot_seconds"]
            if terminated or truncated:
                break
        mine.append((steps, total, backoffs, seconds, float(truncated)))
    assert np.array_equal(np.array(mine), records)
    assert np.array_equal(q, q_loop)
    assert records[:, 4].any() and not records[:, 4].all()  # both endings were met


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_the_vector_env_equals_sync_vector_env_over_the_single_env(env_id, mode):
    n, cap = 7, 60
    fast = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        max_episode_steps=cap, autoreset_mode=mode)  # fmt: skip
    sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", max_episode_steps=cap,
                        vector_kwargs={"autoreset_mode": mode})  # fmt: skip
    assert fast.metadata["autoreset_mode"] == mode
    assert fast.single_observation_space == sync.single_observation_space
    got, want = fast.reset(seed=21), sync.reset(seed=21)
    assert data_equivalence(got, want, exact=True)
    actions = np.random.default_rng(0).integers(0, 3, (400, n))
    ended = finals = 0
    for t, a in enumerate(actions):
        got, want = fast.step(a), sync.step(a)
        assert data_equivalence(got, want, exact=True), f"step {t}"
        ended += int((got[2] | got[3]).sum())
        finals += int(got[4].get("_final_obs", np.zeros(n, bool)).sum())
        if t == 200:  # a reset without a seed continues every robot's stream
            assert data_equivalence(fast.reset(), sync.reset(), exact=True)
    assert ended > 20
    assert finals == (ended if mode == AutoresetMode.SAME_STEP else 0)


def test_vector_robots_are_the_single_env_seeded_seed_plus_i():
    n = 5
    vec = lab_gym.FEILabVectorEnv(n, max_episode_steps=30, autoreset_mode="SameStep")
    obs, _ = vec.reset(seed=[3, 1, 4, 1, 5])
    singles = [gym.make(lab_gym.ENV_ID, max_episode_steps=30) for _ in range(n)]
    assert [env.reset(seed=s)[0] for env, s in zip(singles, [3, 1, 4, 1, 5], strict=True)] \
        == obs.tolist()  # fmt: skip
    with pytest.raises(ValueError, match="action 3 of robot 2"):
        vec.step(np.array([0, 0, 3, 0, 0]))
    with pytest.raises(ValueError, match="engine only"):
        lab_gym.FEILabVectorEnv(2, engine="physics")


def test_sonar_observation_is_the_reference_engines_readings_and_pose(lab):
    env = gym.make(lab_gym.SONAR_ENV_ID)
    ref = ReferenceEngine(lab)
    obs, info = env.reset(seed=5)
    space = env.observation_space
    assert space.shape == (19,) and space.dtype == np.float32
    assert space.high[:16].tolist() == [5.0] * 16 and space.high[16:18].tolist() == [10.0, 7.25]
    for t in range(120):
        x, y, theta = info["pose"]
        k = round(theta / (2 * math.pi / 16)) % 16
        assert np.array_equal(obs[:16], np.float32(ref.readings(x, y, k)))
        assert np.array_equal(obs[16:], np.float32(info["pose"]))
        assert obs in space
        obs, _, terminated, _, info = env.step((t * 7) % 3 if t % 4 == 0 else 0)
        if terminated:
            obs, info = env.reset()
    assert obs[:16].min() < 1.0 < obs[:16].max()


@pytest.mark.parametrize("env_id", IDS)
def test_the_physics_engine_walks_the_same_episode(env_id):
    fast = gym.make(env_id)
    physics = gym.make(env_id, engine="physics")
    a, b = episode(fast, 8, cyclic, 150), episode(physics, 8, cyclic, 150)
    assert len(a) == len(b) > 100
    for (oa, *ra), (ob, *rb) in zip(a, b, strict=True):
        if env_id == lab_gym.ENV_ID:
            assert oa == ob
        else:
            assert np.allclose(oa, ob, atol=1e-4)
        ia, ib = ra[-1], rb[-1]
        assert np.allclose(ia["pose"], ib["pose"], atol=1e-9)
        assert ra[:-1] == rb[:-1]  # reward, terminated, truncated


def test_another_map_by_path_or_text(tmp_path):
    path = tmp_path / "room.toml"
    path.write_text(ROOM)
    small = make_lab(ROOM)
    for kwargs in ({"map": str(path)}, {"map_toml": ROOM}, {"map": small}):
        env = gym.make(lab_gym.ENV_ID, **kwargs)
        assert env.observation_space.n == small.n_states == 20 * 16 * 16
        assert episode(env, 0, cyclic, 50)[0][0] < small.n_states
    sonar = gym.make(lab_gym.SONAR_ENV_ID, map_toml=ROOM)
    assert sonar.observation_space.high[16:18].tolist() == [5.0, 4.0]
    with pytest.raises(ValueError, match="unknown engine 'warp'"):
        gym.make(lab_gym.ENV_ID, engine="warp")
    with pytest.raises(ValueError, match="not one of 0 FORWARD"):
        env = gym.make(lab_gym.ENV_ID).unwrapped
        env.reset(seed=0)
        env.step(3)


def test_ansi_is_the_lab_as_hfdlab_lab_draws_it_with_the_robot_and_its_trail(lab):
    from hfdlab.tui.drawing import lab_text

    env = gym.make(lab_gym.ENV_ID, render_mode="ansi")
    env.reset(seed=3)
    for a in (0, 0, 2, 0, 0, 0):
        env.step(a)
    frame = env.render().splitlines()
    room = lab_text(lab).plain.splitlines()
    assert len(frame) == len(room) + 1 and frame[-1].startswith("step 6  x ")
    changed = [(r, c) for r, (got, want) in enumerate(zip(frame, room, strict=False))
               for c, (g, w) in enumerate(zip(got, want, strict=True)) if g != w]  # fmt: skip
    marks = [frame[r][c] for r, c in changed]
    assert sum(m in "→↗↑↖←↙↓↘" for m in marks) == 1 and set(marks) <= set("→↗↑↖←↙↓↘∘")
    x, y, _ = env.unwrapped._buf[:3]
    i, j = lab.cell_of(x, y)
    assert frame[lab.ny - j][i + 1] in "→↗↑↖←↙↓↘"


def test_a_teacher_demonstration_is_an_episode_of_the_env(lab):
    """The scripted teacher's n-th demonstration starts at reset(seed=its seed) and its
    actions reach the goal through the very states it recorded."""
    seed = derive_seed(derive_seed(0, 3), 0)
    demo = teacher_demonstration(lab, seed)
    run = episode(gym.make(lab_gym.ENV_ID), seed, lambda t, obs: int(demo.actions[t]), len(demo))
    assert [obs for obs, *_ in run[:-1]] == demo.states.tolist()
    assert run[-1][2] and run[-1][1] == 1000.0 and len(run) == len(demo) + 1


def test_rgb_array_draws_room_robot_and_trail(lab):
    seed = derive_seed(derive_seed(0, 3), 0)
    demo = teacher_demonstration(lab, seed)
    env = gym.make(lab_gym.ENV_ID, render_mode="rgb_array")
    env.reset(seed=seed)
    empty = env.render()
    for a in demo.actions[:30]:
        env.step(a)
    frame = env.render()
    p = 8  # pixels a cell
    assert frame.shape == ((lab.ny + 2) * p, (lab.nx + 2) * p, 3) and frame.dtype == np.uint8
    x, y, _ = env.unwrapped._buf[:3]
    row, col = int((lab.ny + 1) * p - y / lab.cell * p), int(p + x / lab.cell * p)
    robot = frame[row - 3:row + 4, col - 3:col + 4].reshape(-1, 3).tolist()
    assert [255, 255, 255] in robot or [240, 50, 50] in robot
    trail = (frame == (0, 200, 224)).all(axis=2).sum()
    assert trail >= 5 * p and not (empty == (0, 200, 224)).all(axis=2).any()
    assert (frame[0, 0] == (235, 235, 235)).all()  # the wall around the room


def test_importing_the_documented_module_registers_and_make_can_import_it():
    code = ("import gymnasium as gym; env = gym.make('hfdlab.sim.gym:hfdlab/FEILab-v0'); "
            "print(env.reset(seed=0)[0] < env.observation_space.n, "
            "'hfdlab/FEILabSonar-v0' in gym.registry)")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)  # fmt: skip
    assert out.stdout.split() == ["True", "True"]
