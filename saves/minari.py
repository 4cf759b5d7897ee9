"""Demonstrations as Minari datasets of ``hfdlab/FEILab-v0`` episodes, written and read
with Minari's own API, in a local directory only (Minari's root: the folder that
``MINARI_DATASETS_PATH`` names, else ``~/.minari/datasets``); nothing here reaches a
hub.

An exported episode is one demonstration: its observations are the recorded states
(one more than the actions: the state it ended in), its actions the recorded ones,
``terminations`` True at the last step (a demonstration ends in the goal),
``truncations`` all False, and ``infos`` the environment's own keys per observation:
``pose`` (x, y, θ: the recorded pose), ``backed_off`` and ``robot_seconds`` (0 for the
start). Rewards and back-off flags are the fast engine's outcome of each recorded pose
and action (a keyboard demonstration was driven on the physics engine, which agrees
with it). A teacher demonstration whose start is the first reset of a seed keeps that
seed, so ``env.reset(seed=episode_seed)`` and its actions replay it exactly. The
dataset's metadata holds the map (TOML), the sources and the session it came from,
under the key ``"hfdlab"``; each episode's metadata its ``source``.

Reading checks the dataset before Minari opens it: its ``metadata.json`` must name
this environment and carry its spaces (so that Minari never makes an environment
from the file, which would import the module the file names), and its map must be
the lab's. Every episode is then checked as a session file's demonstrations are.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from hfdlab.core.demo_sets import MAX_SEARCH, teacher_seed
from hfdlab.core.demonstrations import Demonstration
from hfdlab.core.limits import MAX_DEMONSTRATION_ACTIONS, MAX_DEMONSTRATIONS
from hfdlab.sim import engine
from hfdlab.sim.files import NotARegularFile, kind_problem, read_regular
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import MapError, load_map, parse_map, same_room
from hfdlab.sim.rng import seed_state
from hfdlab.sim.vocabulary import BIN, HEADINGS

ENV_ID = "hfdlab/FEILab-v0"  # hfdlab.sim.gym.ENV_ID, without importing Gymnasium
ROOT_VARIABLE = "MINARI_DATASETS_PATH"  # the variable Minari reads for its root
FORMAT = "hfdlab-demonstrations"
SCHEMA = 1
MAX_METADATA_BYTES = 16 * 2**20
MAX_EPISODES = MAX_DEMONSTRATIONS  # as many as a session holds, and as many actions
MAX_STEPS = MAX_DEMONSTRATION_ACTIONS
# The data file of at most MAX_STEPS steps: observations, actions, rewards, flags and
# infos come to about 60 bytes a step in HDF5, so twice that is ample.
MAX_DATA_BYTES = 120 * MAX_STEPS + 2**20
# Minari's own form of an id, with the version it needs: (namespace/)name-vN.
_ID = re.compile(r"^(?:[-_\w][-_\w/]*[-_\w]+/)?[-_\w]+?-v\d+$")
_SOURCES = {"teacher", "keyboard"}


class DatasetError(ValueError):
    """A dataset that cannot be written or used; the message names it and the problem."""


def check_id(dataset_id: str) -> None:
    if not _ID.fullmatch(dataset_id) or ".." in dataset_id.split("/"):
        raise DatasetError(f"{dataset_id!r} is not a Minari dataset id: it takes the form "
                           "NAMESPACE/NAME-vN, e.g. hfdlab/teacher-v0")  # fmt: skip


@contextlib.contextmanager
def minari_root(root: str | Path | None) -> Iterator[None]:
    """Point Minari at `root` (when given) for the duration."""
    if root is None:
        yield
        return
    before = os.environ.get(ROOT_VARIABLE)
    os.environ[ROOT_VARIABLE] = str(Path(root).expanduser().resolve())
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(ROOT_VARIABLE, None)
        else:
            os.environ[ROOT_VARIABLE] = before


def root_dir() -> Path:
    """Minari's current root folder (as minari.storage.datasets_root_dir finds it, without
    creating it)."""
    return Path(os.environ.get(ROOT_VARIABLE) or os.path.join("~", ".minari", "datasets")
                ).expanduser()  # fmt: skip


def dataset_path(dataset_id: str) -> Path:
    """Where Minari keeps (or would keep) a dataset under its current root."""
    return root_dir() / dataset_id


# -- writing ----------------------------------------------------------------------------


def _teacher_seeds(lab: Lab, demos: Sequence[Demonstration], seed: int | None,
                   sets: Sequence | None = None) -> list[int | None]:  # fmt: skip
    """Each teacher demonstration's seed in the experiment's teacher stream (see
    core.demo_sets: demonstration t of set m of n), where the first reset of that seed
    is its recorded start (else None): first the seeds of the `sets` whose place in the
    stream is known, then every set of as many demonstrations as are the teacher's."""
    out: list[int | None] = [None] * len(demos)
    waiting = {}  # start pose -> the teacher demonstrations that start there
    for index, demo in enumerate(demos):
        if demo.source == "teacher":
            waiting.setdefault(tuple(float(v) for v in demo.poses[0]), []).append(index)
    if seed is None or not waiting:
        return out

    def candidates():
        for s in sets or ():
            if s.index is not None:
                n = len(s.demonstrations)
                yield from (teacher_seed(seed, n, s.index, t) for t in range(n))
        n = sum(len(v) for v in waiting.values())
        for m in range(MAX_SEARCH):
            yield from (teacher_seed(seed, n, m, t) for t in range(n))

    for candidate in candidates():
        x, y, k = engine.random_start(lab.world, seed_state(candidate))
        found = waiting.get((float(x), float(y), float(k)))
        if found:
            out[found.pop(0)] = candidate
            if not any(waiting.values()):
                break
    return out


def episode_buffer(lab: Lab, demo: Demonstration, seed: int | None = None):
    """A demonstration as a Minari EpisodeBuffer of FEILab-v0 steps."""
    from minari.data_collector import EpisodeBuffer

    n = len(demo)
    rewards = np.empty(n)
    backed = np.zeros(n + 1, dtype=np.bool_)
    seconds = np.zeros(n + 1)
    for t in range(n):
        x, y, k = demo.poses[t]
        _, _, _, reward, backed_off, dt, _ = engine.step(lab.world, x, y, int(k),
                                                         int(demo.actions[t]))  # fmt: skip
        rewards[t], backed[t + 1], seconds[t + 1] = reward, backed_off, dt
    end = demo.poses[-1]
    last = engine.state_index(lab.world, end[0], end[1], int(end[2]))
    terminations = np.zeros(n, dtype=np.bool_)
    terminations[-1] = bool(lab.world.goal[last // HEADINGS])
    pose = demo.poses.copy()
    pose[:, 2] *= BIN
    return EpisodeBuffer(
        seed=seed,
        observations=np.append(demo.states, last).astype(np.int64),
        actions=demo.actions.astype(np.int64),
        rewards=rewards,
        terminations=terminations,
        truncations=np.zeros(n, dtype=np.bool_),
        infos={"pose": pose, "backed_off": backed, "robot_seconds": seconds},
    )


def export_dataset(
    lab: Lab, demonstrations: Sequence[Demonstration], dataset_id: str, *,
    root: str | Path | None = None, seed: int | None = None, origin: str = "",
    app_version: str = "unknown", sets: Sequence | None = None,
) -> Path:  # fmt: skip
    """Write `demonstrations` as the Minari dataset `dataset_id` (under `root`, or
    Minari's own root) and return its folder. `seed` is the experiment's seed, to name
    each teacher demonstration's seed (`sets`, the session's demonstration sets, say
    where in the teacher stream they lie); `origin` the session it came from. Minari never
    overwrites a dataset; an export that fails leaves none behind."""
    check_id(dataset_id)
    demos = [d for d in demonstrations if len(d) > 0]
    if not demos:
        raise DatasetError(f"{dataset_id}: no demonstration to export")
    if len(demos) > MAX_EPISODES or sum(len(d) for d in demos) > MAX_STEPS:
        raise DatasetError(f"{dataset_id}: more than {MAX_EPISODES:,} demonstrations or "
                           f"{MAX_STEPS:,} actions")  # fmt: skip
    with minari_root(root):
        path = dataset_path(dataset_id)
        if path.exists():
            raise DatasetError(f"{dataset_id}: a dataset already exists at {path} (Minari "
                               "never overwrites one: choose another name or version)")  # fmt: skip
        import gymnasium as gym
        import minari

        import hfdlab.sim.gym  # noqa: F401  (registers the environment)

        builtin = same_room(lab.map, load_map())
        env = gym.make(ENV_ID, **({} if builtin else {"map_toml": lab.map.to_toml()}))
        seeds = _teacher_seeds(lab, demos, seed, sets)
        buffers = [episode_buffer(lab, d, s) for d, s in zip(demos, seeds, strict=True)]
        sources = sorted({d.source for d in demos})
        try:
            with warnings.catch_warnings():
                # Minari asks for a code permalink, an e-mail, an evaluation env and
                # reference scores: a lab's demonstrations have none to give.
                warnings.simplefilter("ignore", UserWarning)
                dataset = minari.create_dataset_from_buffers(
                    dataset_id, buffers, env=env, eval_env=env.spec,
                    algorithm_name=" and ".join(f"hfdlab {s}" for s in sources),
                    author="hfdlab", data_format="hdf5",
                    description=(f"{len(demos)} demonstrations ({', '.join(sources)}) in "
                                 f"{lab.map.name}, exported by hfdlab"
                                 + (f" from {origin}" if origin else "")),
                )  # fmt: skip
            dataset.storage.update_metadata({"hfdlab": {
                "format": FORMAT, "schema": SCHEMA, "map": lab.map.to_toml(),
                "sources": [d.source for d in demos], "session": origin,
                "app_version": app_version,
            }})  # fmt: skip
            dataset.storage.update_episode_metadata([{"source": d.source} for d in demos])
        except BaseException:
            shutil.rmtree(path, ignore_errors=True)
            raise
        finally:
            env.close()
    return path


# -- reading ----------------------------------------------------------------------------


def _metadata(dataset_id: str, path: Path) -> dict:
    file = path / "data" / "metadata.json"
    fail = f"minari:{dataset_id}"
    if not file.exists():
        raise DatasetError(f"{fail}: no such dataset under {root_dir()} (Minari's root: "
                           f"${ROOT_VARIABLE}, else ~/.minari/datasets)")  # fmt: skip
    try:
        meta = json.loads(read_regular(file, MAX_METADATA_BYTES).decode("utf-8"))
    except NotARegularFile as exc:
        raise DatasetError(f"{fail}: metadata.json {exc}") from None
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise DatasetError(f"{fail}: metadata.json cannot be read ({exc})") from None
    if not isinstance(meta, dict):
        raise DatasetError(f"{fail}: metadata.json is not a JSON object")
    return meta


def _env_spec(meta: dict, fail: str) -> dict:
    text = meta.get("env_spec")
    if not isinstance(text, str):
        raise DatasetError(f"{fail}: names no environment (it must be a dataset of {ENV_ID})")
    try:
        spec = json.loads(text)
    except ValueError:
        spec = None
    if not isinstance(spec, dict) or not isinstance(spec.get("id"), str):
        raise DatasetError(f"{fail}: its environment spec cannot be read")
    if spec["id"] != ENV_ID:
        env = "".join(c if c.isprintable() else "?" for c in spec["id"])[:80]
        raise DatasetError(f"{fail}: a dataset of {env}, not of {ENV_ID}")
    return spec


def _check_data_files(folder: Path, fail: str) -> None:
    """Every file Minari will open is a regular file of a bounded size (a FIFO would
    block it for ever, a device never end)."""
    try:
        for item in folder.iterdir():
            problem = kind_problem(item.stat().st_mode)
            if problem:
                raise DatasetError(f"{fail}: data/{item.name} {problem}")
            if item.stat().st_size > MAX_DATA_BYTES:
                raise DatasetError(f"{fail}: data/{item.name} is larger than a dataset of "
                                   f"{MAX_STEPS:,} steps")  # fmt: skip
    except OSError as exc:
        raise DatasetError(f"{fail}: cannot be read ({exc.strerror or exc})") from None


def _dataset_map(meta: dict, spec: dict, fail: str):
    """The map the dataset's episodes were recorded on."""
    ours = meta.get("hfdlab")
    kwargs = spec.get("kwargs") if isinstance(spec.get("kwargs"), dict) else {}
    try:
        if isinstance(ours, dict) and isinstance(ours.get("map"), str):
            return parse_map(ours["map"], f"{fail} (its map)")
        if isinstance(kwargs.get("map_toml"), str):
            return parse_map(kwargs["map_toml"], f"{fail} (its map)")
        if kwargs.get("map") is not None:
            # A path on the machine that wrote it: hfdlab reads no file a dataset names.
            raise DatasetError(f"{fail}: names its map by a path, not by its text "
                               "(export it with hfdlab, which carries the map)")  # fmt: skip
        return load_map()
    except MapError as exc:
        raise DatasetError(str(exc)) from None


def dataset_lab(dataset_id: str, *, root: str | Path | None = None) -> Lab:
    """The lab of the map a dataset of FEILab-v0 was recorded on."""
    fail = f"minari:{dataset_id}"
    check_id(dataset_id)
    with minari_root(root):
        meta = _metadata(dataset_id, dataset_path(dataset_id))
        room = _dataset_map(meta, _env_spec(meta, fail), fail)
    try:
        return Lab.from_map(room)
    except MapError as exc:
        raise DatasetError(str(exc)) from None


def load_dataset_demonstrations(dataset_id: str, lab: Lab, *,
                                root: str | Path | None = None) -> list[Demonstration]:  # fmt: skip
    """The episodes of a Minari dataset of FEILab-v0 on `lab`'s map, as demonstrations.
    Any problem is a :class:`DatasetError` naming the dataset."""
    fail = f"minari:{dataset_id}"
    check_id(dataset_id)
    with minari_root(root):
        path = dataset_path(dataset_id)
        meta = _metadata(dataset_id, path)
        spec = _env_spec(meta, fail)
        for key in ("observation_space", "action_space"):
            if not isinstance(meta.get(key), str):
                raise DatasetError(f"{fail}: metadata.json lacks its {key}")
        room = _dataset_map(meta, spec, fail)
        if not same_room(room, lab.map):
            raise DatasetError(f"{fail}: recorded on another map ({room.name}), not on this "
                               f"lab's ({lab.map.name}); give that map with --map")  # fmt: skip
        if not isinstance(meta.get("total_episodes"), int) or not (
            0 < meta["total_episodes"] <= MAX_EPISODES
        ):
            raise DatasetError(f"{fail}: holds no episodes, or more than {MAX_EPISODES:,}")
        if not isinstance(meta.get("total_steps"), int) or meta["total_steps"] > MAX_STEPS:
            raise DatasetError(f"{fail}: holds more than {MAX_STEPS:,} steps")
        _check_data_files(path / "data", fail)
        try:
            import minari

            dataset = minari.load_dataset(dataset_id)
            space = dataset.observation_space
            actions = dataset.action_space
            episodes = list(dataset.iterate_episodes())
            sources = [m.get("source") for m in dataset.storage.get_episode_metadata(
                dataset.episode_indices)]  # fmt: skip
        except DatasetError:
            raise
        except Exception as exc:  # h5py, Minari and numpy raise many kinds on a bad file
            raise DatasetError(f"{fail}: cannot be read ({type(exc).__name__}: "
                               f"{str(exc)[:200]})") from None  # fmt: skip
    n_states = getattr(space, "n", None)
    if type(space).__name__ != "Discrete" or n_states != lab.n_states:
        raise DatasetError(f"{fail}: its observations are not this lab's {lab.n_states:,} "
                           "states")  # fmt: skip
    if type(actions).__name__ != "Discrete" or getattr(actions, "n", None) != 3:
        raise DatasetError(f"{fail}: its actions are not the lab's three")
    return [_demonstration(lab, ep, src, f"{fail}: episode {ep.id}")
            for ep, src in zip(episodes, sources, strict=True)]  # fmt: skip


def _demonstration(lab: Lab, episode, source, fail: str) -> Demonstration:
    obs = np.asarray(episode.observations)
    actions = np.asarray(episode.actions)
    n = len(actions)
    if n == 0 or obs.shape != (n + 1,) or actions.shape != (n,):
        raise DatasetError(f"{fail} has {obs.shape} observations for {actions.shape} actions")
    if obs.dtype.kind not in "iu" or actions.dtype.kind not in "iu":
        raise DatasetError(f"{fail} holds observations or actions that are not whole numbers")
    if ((obs < 0) | (obs >= lab.n_states)).any():
        raise DatasetError(f"{fail} has a state outside this lab's {lab.n_states:,}")
    if ((actions < 0) | (actions > 2)).any():
        raise DatasetError(f"{fail} has an action other than 0, 1, 2")
    infos = episode.infos if isinstance(episode.infos, dict) else {}
    pose = np.asarray(infos.get("pose", np.zeros(0)))
    if pose.shape != (n + 1, 3) or pose.dtype.kind != "f" or not np.isfinite(pose).all():
        raise DatasetError(f"{fail} has no pose (x, y, θ) for each observation in its infos")
    pose = pose.astype(np.float64)
    m = lab.map
    if ((pose[:, 0] < 0) | (pose[:, 0] > m.width) | (pose[:, 1] < 0)
            | (pose[:, 1] > m.height)).any():  # fmt: skip
        raise DatasetError(f"{fail} has a pose outside the room")
    k = np.round(pose[:, 2] / BIN)
    if not (np.abs(pose[:, 2] - k * BIN) < 1e-9).all():
        raise DatasetError(f"{fail} has a heading that is not a bin's centre")
    poses = np.column_stack([pose[:, :2], k % HEADINGS])
    # engine.state_index, for every pose at once
    i = np.clip((poses[:, 0] / lab.cell).astype(np.int64), 0, lab.nx - 1)
    j = np.clip((poses[:, 1] / lab.cell).astype(np.int64), 0, lab.ny - 1)
    states = (j * lab.nx + i) * HEADINGS + poses[:, 2].astype(np.int64)
    if not np.array_equal(states, obs):
        t = int(np.flatnonzero(states != obs)[0])
        raise DatasetError(f"{fail}: observation {t} is not the state of its pose")
    name = source if isinstance(source, str) and source in _SOURCES else "minari"  # a known word
    return Demonstration(obs[:-1].astype(np.int64), actions.astype(np.int64), poses, name)
