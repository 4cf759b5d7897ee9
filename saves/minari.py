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

Reading is hfdlab's own, never Minari's (which would make the environment a dataset
names, importing its module): the dataset's folder is resolved once, from the same
root Minari uses (a ``$MINARI_DATASETS_PATH`` that begins with ``~`` is refused, as
Minari would not expand it), and is a received folder: nothing below it may be a link
or anything but a regular file. Its ``metadata.json`` must name this environment,
carry its spaces and the lab's map; its data file is surveyed before any data is read
(see :mod:`hfdlab.saves.dataset_file`), and every episode is then checked as a session
file's demonstrations are.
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
from hfdlab.sim.files import NotARegularFile, check_tree, open_within, read_within
from hfdlab.sim.lab import Lab
from hfdlab.sim.maps import MapError, load_map, parse_map, same_room
from hfdlab.sim.rng import seed_state
from hfdlab.sim.vocabulary import BIN, HEADINGS

from .dataset_file import DataFileError, Episode, read_episodes

ENV_ID = "hfdlab/FEILab-v0"  # hfdlab.sim.gym.ENV_ID, without importing Gymnasium
ROOT_VARIABLE = "MINARI_DATASETS_PATH"  # the variable Minari reads for its root
DEFAULT_ROOT = os.path.join("~", ".minari", "datasets")  # Minari's root without it
FORMAT = "hfdlab-demonstrations"
SCHEMA = 1
MAX_METADATA_BYTES = 16 * 2**20
MAX_FOLDER_ENTRIES = 100  # files and folders in a dataset's folder (Minari writes three)
MAX_ID_CHARS = 200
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
    if len(dataset_id) > MAX_ID_CHARS:
        raise DatasetError(f"{_printable(dataset_id[:40])!r}… is not a Minari dataset id: "
                           f"it is longer than {MAX_ID_CHARS} characters")  # fmt: skip
    if not _ID.fullmatch(dataset_id) or ".." in dataset_id.split("/"):
        raise DatasetError(f"{dataset_id!r} is not a Minari dataset id: it takes the form "
                           "NAMESPACE/NAME-vN, e.g. hfdlab/teacher-v0")  # fmt: skip


def resolved_root(root: str | Path | None = None) -> Path:
    """Minari's root folder as one absolute path, resolved once, for both checking and
    loading (or writing): `root` when given (a folder the user named: ``~`` expands),
    else ``$MINARI_DATASETS_PATH`` as Minari reads it (relative to the current folder),
    else ``~/.minari/datasets``. A variable that begins with ``~`` is refused: Minari
    does not expand it (it would use a folder named ``~`` here), so a reader that did
    would check one folder while Minari used another."""
    value = os.environ.get(ROOT_VARIABLE) if root is None else str(root)
    shown = f"${ROOT_VARIABLE}" if root is None else str(root)
    if root is None and value and value.startswith("~"):
        raise DatasetError(f"${ROOT_VARIABLE} is {_printable(value)!r}: Minari does not expand "
                           f"a leading ~ (it would use a folder named ~ in {Path.cwd()}); "
                           "give the folder without ~, e.g. "
                           f"{_printable(os.path.expanduser(value))}")  # fmt: skip
    # An empty variable is as none: Minari cannot make a root of "" either.
    where = Path(value or DEFAULT_ROOT).expanduser()
    try:
        os.stat(where)
    except FileNotFoundError:
        pass  # made when a dataset is written; reading says there is no such dataset
    except OSError as exc:  # a name longer than the system allows, a loop of links
        shown = shown if len(shown) <= 200 else shown[:200] + "…"
        raise DatasetError(f"{_printable(shown)}: cannot be used as Minari's root "
                           f"({exc.strerror or exc})") from None  # fmt: skip
    return Path(os.path.realpath(where))


def _printable(text: str) -> str:
    return "".join(c if c.isprintable() else "?" for c in text)


@contextlib.contextmanager
def minari_root(root: Path) -> Iterator[None]:
    """Point Minari at the resolved folder `root` for the duration, so that it writes
    exactly where hfdlab checked."""
    before = os.environ.get(ROOT_VARIABLE)
    os.environ[ROOT_VARIABLE] = str(root)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(ROOT_VARIABLE, None)
        else:
            os.environ[ROOT_VARIABLE] = before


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
    episode_metadata: Sequence[dict] | None = None,
) -> Path:  # fmt: skip
    """Write `demonstrations` as the Minari dataset `dataset_id` (under `root`, or
    Minari's own root) and return its folder. `seed` is the experiment's seed, to name
    each teacher demonstration's seed (`sets`, the session's demonstration sets, say
    where in the teacher stream they lie); `origin` the session it came from. Minari never
    overwrites a dataset; an export that fails leaves none behind. `episode_metadata`
    (one table per demonstration, all of them non-empty) adds keys to each episode's."""
    check_id(dataset_id)
    demos = [d for d in demonstrations if len(d) > 0]
    extra = list(episode_metadata) if episode_metadata is not None else [{} for _ in demos]
    if len(extra) != len(demos):
        raise ValueError("episode_metadata needs one table per non-empty demonstration")
    if not demos:
        raise DatasetError(f"{dataset_id}: no demonstration to export")
    if len(demos) > MAX_EPISODES or sum(len(d) for d in demos) > MAX_STEPS:
        raise DatasetError(f"{dataset_id}: more than {MAX_EPISODES:,} demonstrations or "
                           f"{MAX_STEPS:,} actions")  # fmt: skip
    base = resolved_root(root)
    path = base / dataset_id
    with minari_root(base):
        if os.path.lexists(path):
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
            dataset.storage.update_episode_metadata([{**e, "source": d.source}
                                                     for d, e in zip(demos, extra, strict=True)])
        except BaseException:
            shutil.rmtree(path, ignore_errors=True)
            raise
        finally:
            env.close()
    return path


# -- reading ----------------------------------------------------------------------------


def _folder(dataset_id: str, root: str | Path | None) -> Path:
    """The dataset's folder, resolved once (the root and the dataset's own name: links
    the user made there are theirs), and refused when anything below it is a link, a
    FIFO, a device or a socket: it is a folder one received."""
    fail = f"minari:{dataset_id}"
    check_id(dataset_id)
    try:
        base = resolved_root(root)
    except DatasetError as exc:
        raise DatasetError(f"{fail}: {exc}") from None
    folder = base / dataset_id
    try:
        if not os.path.lexists(folder / "data" / "metadata.json"):
            raise DatasetError(f"{fail}: no such dataset under {base} (Minari's root: "
                               f"${ROOT_VARIABLE}, else ~/.minari/datasets)")  # fmt: skip
        folder = Path(os.path.realpath(folder))
        check_tree(folder, max_entries=MAX_FOLDER_ENTRIES)
    except NotARegularFile as exc:
        raise DatasetError(f"{fail}: {exc}") from None
    except OSError as exc:
        raise DatasetError(f"{fail}: cannot be read ({exc.strerror or exc})") from None
    return folder


def _metadata(folder: Path, fail: str) -> dict:
    try:
        meta = _json(read_within(folder, "data/metadata.json", MAX_METADATA_BYTES), fail,
                     "metadata.json")  # fmt: skip
    except NotARegularFile as exc:
        raise DatasetError(f"{fail}: {exc}") from None
    except OSError as exc:
        raise DatasetError(f"{fail}: metadata.json cannot be read ({exc.strerror or exc})"
                           ) from None  # fmt: skip
    if not isinstance(meta, dict):
        raise DatasetError(f"{fail}: metadata.json is not a JSON object")
    return meta


def _json(text: str | bytes, fail: str, what: str):
    try:
        return json.loads(text)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise DatasetError(f"{fail}: {what} cannot be read ({str(exc)[:200]})") from None


def _env_spec(meta: dict, fail: str) -> dict:
    text = meta.get("env_spec")
    if not isinstance(text, str):
        raise DatasetError(f"{fail}: names no environment (it must be a dataset of {ENV_ID})")
    spec = _json(text, fail, "its environment spec")
    if not isinstance(spec, dict) or not isinstance(spec.get("id"), str):
        raise DatasetError(f"{fail}: its environment spec cannot be read")
    if spec["id"] != ENV_ID:
        raise DatasetError(f"{fail}: a dataset of {_printable(spec['id'])[:80]}, not of {ENV_ID}")
    return spec


def _space(meta: dict, key: str, n: int, fail: str, what: str) -> None:
    """Refuse a dataset whose `key` is not Minari's form of Discrete(n) (read as JSON:
    hfdlab never has Gymnasium or Minari build a space or an environment from it)."""
    if not isinstance(meta.get(key), str):
        raise DatasetError(f"{fail}: metadata.json lacks its {key}")
    space = _json(meta[key], fail, f"its {key}")
    if not isinstance(space, dict) or space.get("type") != "Discrete" \
            or space.get("n") != n or space.get("start", 0) != 0:  # fmt: skip
        raise DatasetError(f"{fail}: its {what}")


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


def load_dataset(dataset_id: str, lab: Lab | None = None, *,
                 root: str | Path | None = None) -> tuple[Lab, list[Demonstration]]:  # fmt: skip
    """The lab and the episodes (as demonstrations) of a Minari dataset of FEILab-v0:
    on `lab`'s map (a dataset of another is refused), else on the dataset's own. The
    dataset's folder is found once; its ``metadata.json`` and its data file are read
    by hfdlab from there (never by Minari, which would build the environment a dataset
    names), each checked as it is read. Any problem is a :class:`DatasetError` naming
    the dataset."""
    fail = f"minari:{dataset_id}"
    folder = _folder(dataset_id, root)
    meta = _metadata(folder, fail)
    spec = _env_spec(meta, fail)
    room = _dataset_map(meta, spec, fail)
    if lab is None:
        try:
            lab = Lab.from_map(room)
        except MapError as exc:
            raise DatasetError(str(exc)) from None
    elif not same_room(room, lab.map):
        raise DatasetError(f"{fail}: recorded on another map ({room.name}), not on this "
                           f"lab's ({lab.map.name}); give that map with --map")  # fmt: skip
    _space(meta, "observation_space", lab.n_states, fail,
           f"observations are not this lab's {lab.n_states:,} states")  # fmt: skip
    _space(meta, "action_space", 3, fail, "actions are not the lab's three")
    if meta.get("data_format", "hdf5") != "hdf5":
        raise DatasetError(f"{fail}: stored as {_printable(str(meta['data_format']))[:40]}; "
                           "hfdlab reads Minari's HDF5 datasets")  # fmt: skip
    episodes = meta.get("total_episodes")
    if type(episodes) is not int or not 0 < episodes <= MAX_EPISODES:
        raise DatasetError(f"{fail}: holds no episodes, or more than {MAX_EPISODES:,}")
    data = "data/main_data.hdf5"
    try:
        with open_within(folder, data, MAX_DATA_BYTES) as raw:
            read = read_episodes(raw, episodes=episodes, max_steps=MAX_STEPS,
                                 max_bytes=MAX_DATA_BYTES)  # fmt: skip
    except (NotARegularFile, DataFileError) as exc:
        raise DatasetError(f"{fail}: {data} {exc}" if isinstance(exc, DataFileError)
                           else f"{fail}: {exc}") from None  # fmt: skip
    except Exception as exc:  # h5py and numpy raise many kinds on a damaged file
        raise DatasetError(f"{fail}: {data} cannot be read ({type(exc).__name__}: "
                           f"{str(exc)[:200]})") from None  # fmt: skip
    return lab, [_demonstration(lab, ep, f"{fail}: episode {ep.index}") for ep in read]


def load_dataset_demonstrations(dataset_id: str, lab: Lab, *,
                                root: str | Path | None = None) -> list[Demonstration]:  # fmt: skip
    """The episodes of a Minari dataset of FEILab-v0 on `lab`'s map, as demonstrations
    (see :func:`load_dataset`)."""
    return load_dataset(dataset_id, lab, root=root)[1]


def _demonstration(lab: Lab, episode: Episode, fail: str) -> Demonstration:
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
    pose = np.asarray(episode.pose)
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
    source = episode.source
    name = source if isinstance(source, str) and source in _SOURCES else "minari"  # a known word
    return Demonstration(obs[:-1].astype(np.int64), actions.astype(np.int64), poses, name)
