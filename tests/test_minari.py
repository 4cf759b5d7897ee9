"""Demonstrations as Minari datasets: the round trip session → dataset → HfDAQL, what
Minari itself reads back, and one line + exit 2 for a dataset that does not fit."""

import json
import os
import shutil

import gymnasium as gym
import minari
import numpy as np
import pytest

import hfdlab.sim.gym  # noqa: F401  (registers the environments)
from hfdlab.core.demo_sets import teacher_set
from hfdlab.core.demonstrations import Recorder, teacher_demonstration
from hfdlab.core.experiment import Experiment
from hfdlab.saves.minari import DatasetError, export_dataset, load_dataset_demonstrations
from hfdlab.saves.session import Session, load_session, save_session
from hfdlab.sim.physics import PhysicsEngine
from hfdlab.sim.rng import derive_seed
from hfdlab.tui.cli import main

from .conftest import ROOM, make_lab

TRAIN = ("train", "--algorithms", "hfdaql", "--episodes", "4", "--sessions", "2",
         "--max-steps", "20000", "--quiet", "--no-plots")  # fmt: skip


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture()
def root(tmp_path, monkeypatch):
    """Minari's root for the test: a fresh folder, never ~/.minari."""
    folder = tmp_path / "datasets"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(folder))
    return folder


def records(path):
    r = load_session(path).results
    return r.records, r.heuristic


def test_round_trip_session_to_minari_to_hfdaql_gives_the_session_files_results(
    capsys, tmp_path, root
):
    session = tmp_path / "teacher.hfd"
    code, _, err = run(capsys, *TRAIN, "--seed", "0", "--save", str(session))
    assert code == 0, err
    code, out, err = run(capsys, "export", str(session), "--minari", "hfdlab/teacher-v0",
                         "--path", str(root))  # fmt: skip
    assert code == 0, err
    assert "wrote 5 demonstrations" in out and (root / "hfdlab" / "teacher-v0").is_dir()

    # Another seed, so that demonstrations that were not read would show.
    from_file, from_dataset, teacher = (tmp_path / n for n in ("f.hfd", "d.hfd", "t.hfd"))
    for source, target in ((str(session), from_file), ("minari:hfdlab/teacher-v0", from_dataset)):
        code, _, err = run(capsys, *TRAIN, "--seed", "1", "--demos-from", source,
                           "--save", str(target))  # fmt: skip
        assert code == 0, err
    assert run(capsys, *TRAIN, "--seed", "1", "--save", str(teacher))[0] == 0
    (a, ha), (b, hb), (_, hc) = records(from_file), records(from_dataset), records(teacher)
    assert np.array_equal(a, b) and np.array_equal(ha, hb)
    assert not np.array_equal(ha, hc)  # seed 1's own teacher would have given another H
    original = load_session(session).demonstrations
    back = load_session(from_dataset).demonstrations
    assert [d.source for d in back] == ["teacher"] * 5
    for x, y in zip(original, back, strict=True):
        assert np.array_equal(x.states, y.states) and np.array_equal(x.actions, y.actions)
        assert np.array_equal(x.poses, y.poses)


def keyboard_demonstration(lab, seed):
    """A demonstration driven on the physics engine, as the keyboard records one (the
    teacher's choices stand in for a person's)."""
    demo = teacher_demonstration(lab, seed)
    x, y, k = demo.poses[0]
    physics = PhysicsEngine(lab)
    physics.reset(x, y, int(k))
    rec = Recorder(lab, x, y, int(k))
    for a in demo.actions:
        out = physics.step(int(a))
        rec.record(int(a), out.x, out.y, out.k)
    return rec.finish("keyboard")


def test_minari_reads_the_episodes_and_each_teacher_seed_replays_its_episode(lab, root):
    teacher = teacher_set(lab, 7, 3, 0)  # a set of the teacher stream of seed 7
    keyboard = keyboard_demonstration(lab, derive_seed(99, 1))
    demos = [teacher[0], keyboard, teacher[1], teacher[2]]
    export_dataset(lab, demos, "class/mixed-v2", seed=7, origin="lesson.hfd")

    dataset = minari.load_dataset("class/mixed-v2")
    assert dataset.total_episodes == 4 and dataset.spec.env_spec.id == "hfdlab/FEILab-v0"
    assert dataset.total_steps == sum(len(d) for d in demos)
    meta = dataset.storage.metadata
    assert meta["hfdlab"]["map"] == lab.map.to_toml() and meta["hfdlab"]["session"] == "lesson.hfd"
    episode_meta = list(dataset.storage.get_episode_metadata(range(4)))
    assert [m["source"] for m in episode_meta] == ["teacher", "keyboard", "teacher", "teacher"]
    assert "seed" not in episode_meta[1]
    env = dataset.recover_environment()
    for ep, demo, m in zip(dataset.iterate_episodes(), demos, episode_meta, strict=True):
        assert np.array_equal(ep.observations[:-1], demo.states)
        assert np.array_equal(ep.actions, demo.actions)
        assert ep.terminations[-1] and not ep.terminations[:-1].any() and not ep.truncations.any()
        assert np.array_equal(ep.infos["pose"][:, :2], demo.poses[:, :2])
        if demo.source != "teacher":
            continue
        obs, info = env.reset(seed=int(m["seed"]))  # the episode again, from its seed
        assert obs == ep.observations[0]
        for t, a in enumerate(ep.actions):
            obs, reward, terminated, _, info = env.step(a)
            assert (obs, reward, terminated) == (ep.observations[t + 1], ep.rewards[t],
                                                 ep.terminations[t])  # fmt: skip
            assert info["backed_off"] == ep.infos["backed_off"][t + 1]
    back = load_dataset_demonstrations("class/mixed-v2", lab)
    assert [d.source for d in back] == ["teacher", "keyboard", "teacher", "teacher"]
    assert np.array_equal(back[1].poses, keyboard.poses)


def test_export_takes_one_source_and_refuses_what_it_cannot_write(capsys, tmp_path, root, lab):
    demos = [keyboard_demonstration(lab, derive_seed(5, n)) for n in range(2)]
    session = tmp_path / "kb.hfd"
    save_session(session, Session(lab, Experiment(), demos))
    code, out, err = run(capsys, "export", str(session), "--minari", "kb/drive-v0",
                         "--source", "keyboard")  # fmt: skip
    assert code == 0 and "wrote 2 demonstrations" in out, err
    for argv, words in (
        (["--minari", "kb/drive-v0"], "a dataset already exists"),
        (["--minari", "kb/other-v0", "--source", "teacher"], "holds no teacher demonstrations"),
        (["--minari", "no-version"], "is not a Minari dataset id"),
        (["--minari", "../escape-v0"], "is not a Minari dataset id"),
        (["--minari", "kb/x-v0", "--path", str(session)], "not a folder"),
    ):
        code, _, err = run(capsys, "export", str(session), *argv)
        assert code == 2 and words in err and len(err.strip().splitlines()) == 1, err
    assert sorted(p.name for p in (root / "kb").iterdir() if p.is_dir()) == ["drive-v0"]
    code, _, err = run(capsys, "export", str(tmp_path / "none.hfd"), "--minari", "kb/y-v0")
    assert code == 2 and "none.hfd: no such file" in err


def cartpole_dataset(dataset_id):
    from minari.data_collector import EpisodeBuffer

    buffer = EpisodeBuffer(observations=np.zeros((3, 4), dtype=np.float32),
                           actions=np.array([0, 1]), rewards=[1.0, 1.0],
                           terminations=[False, True], truncations=[False, False])  # fmt: skip
    minari.create_dataset_from_buffers(dataset_id, [buffer], env="CartPole-v1",
                                       algorithm_name="none", author="t", description="t",
                                       code_permalink="t", author_email="t")  # fmt: skip


def test_a_dataset_that_does_not_fit_is_one_line_and_exit_2(capsys, tmp_path, root, lab):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cartpole_dataset("other/cartpole-v0")
    room = make_lab(ROOM)
    export_dataset(room, [teacher_demonstration(room, 1)], "room/small-v0")
    export_dataset(lab, [teacher_demonstration(lab, 2)], "lab/good-v0")
    good = root / "lab" / "good-v0" / "data"

    def broken(name, edit):
        target = root / "lab" / f"{name}-v0"
        shutil.copytree(good.parent, target)
        meta = json.loads((target / "data" / "metadata.json").read_text())
        meta["dataset_id"] = f"lab/{name}-v0"
        (target / "data" / "metadata.json").write_text(edit(meta))

    broken("nospaces", lambda m: json.dumps({k: v for k, v in m.items()
                                             if k != "observation_space"}))  # fmt: skip
    broken("garbage", lambda m: "{not json")
    broken("renamed", lambda m: json.dumps({**m, "env_spec": m["env_spec"].replace(
        "hfdlab/FEILab-v0", "os:system")}))  # fmt: skip
    # Without its spaces, Minari would make the environment the file names, running
    # its entry point: here one that deletes a folder.
    marker = tmp_path / "still-here"
    marker.mkdir()

    def hostile(m):
        spec = json.loads(m["env_spec"])
        spec.update(entry_point="shutil:rmtree", kwargs={"path": str(marker)})
        return json.dumps({**{k: v for k, v in m.items() if k != "action_space"},
                           "env_spec": json.dumps(spec)})  # fmt: skip

    broken("hostile", hostile)

    def by_path(m):
        spec = json.loads(m["env_spec"])
        spec["kwargs"] = {"map": "/etc/passwd"}
        return json.dumps({**{k: v for k, v in m.items() if k != "hfdlab"},
                           "env_spec": json.dumps(spec)})  # fmt: skip

    broken("bypath", by_path)
    broken("fifo", json.dumps)
    fifo = root / "lab" / "fifo-v0" / "data" / "main_data.hdf5"
    fifo.unlink()
    os.mkfifo(fifo)  # h5py would wait on it for ever
    shutil.copytree(good.parent, root / "lab" / "moved-v0")  # poses that are not its states
    import h5py

    with h5py.File(root / "lab" / "moved-v0" / "data" / "main_data.hdf5", "a") as f:
        f["episode_0/infos/pose"][1, 0] += 1.0
    for spec, words in (
        ("minari:other/cartpole-v0", "a dataset of CartPole-v1, not of hfdlab/FEILab-v0"),
        ("minari:room/small-v0", "recorded on another map (test room)"),
        ("minari:lab/none-v0", "no such dataset under"),
        ("minari:lab/nospaces-v0", "lacks its observation_space"),
        ("minari:lab/garbage-v0", "metadata.json cannot be read"),
        ("minari:lab/renamed-v0", "a dataset of os:system, not of hfdlab/FEILab-v0"),
        ("minari:lab/hostile-v0", "lacks its action_space"),
        ("minari:lab/bypath-v0", "names its map by a path"),
        ("minari:lab/fifo-v0", "data/main_data.hdf5 is a FIFO (named pipe), not a file"),
        ("minari:lab/moved-v0", "observation 1 is not the state of its pose"),
        ("minari:bad id", "is not a Minari dataset id"),
    ):
        code, _, err = run(capsys, "train", "--demos-from", spec, "--episodes", "1", "--quiet")
        assert code == 2, (spec, err)
        assert words in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert marker.is_dir()
    code, _, err = run(capsys, *TRAIN, "--demos-from", "minari:lab/good-v0")
    assert code == 0, err
    with pytest.raises(DatasetError, match="another map"):
        load_dataset_demonstrations("lab/good-v0", room)
    room_map = tmp_path / "room.toml"
    room_map.write_text(ROOM)
    code, _, err = run(capsys, *TRAIN, "--map", str(room_map), "--demos-from",
                       "minari:room/small-v0")  # fmt: skip
    assert code == 0, err
    assert gym.make("hfdlab/FEILab-v0", map_toml=ROOM).observation_space.n == room.n_states
