"""Hostile Minari datasets (a folder one received from someone else): none runs code,
none makes hfdlab read a file outside the dataset, none blocks or decompresses past
the limits; each is one line and exit 2, and the good dataset beside it still loads."""

import json
import os
import shutil
import subprocess
import sys
import zlib

import h5py
import numpy as np
import pytest

from hfdlab.core.demonstrations import teacher_demonstration
from hfdlab.saves.minari import export_dataset
from hfdlab.tui.cli import main

DATA = "data/main_data.hdf5"
TRAIN = ("train", "--episodes", "1", "--quiet", "--no-plots")
# A subprocess that runs the CLI and prints its own peak memory (KiB) last.
RUN_MEASURED = ("import resource, sys\n"
                "from hfdlab.tui.cli import main\n"
                "code = main(sys.argv[1:])\n"
                "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
                "sys.exit(code)\n")  # fmt: skip


@pytest.fixture()
def root(tmp_path, monkeypatch):
    folder = tmp_path / "datasets"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(folder))
    return folder


@pytest.fixture()
def good(root, lab):
    """A dataset of two teacher demonstrations exported by hfdlab: lab/good-v0."""
    export_dataset(lab, [teacher_demonstration(lab, 2), teacher_demonstration(lab, 3)],
                   "lab/good-v0")  # fmt: skip
    return root / "lab" / "good-v0"


def variant(good, name, edit=None):
    """A copy of the good dataset as lab/NAME-v0, its data file changed by `edit(f)`
    (an h5py File open for writing)."""
    target = good.parent / f"{name}-v0"
    shutil.copytree(good, target)
    meta = json.loads((target / "data" / "metadata.json").read_text())
    meta["dataset_id"] = f"lab/{name}-v0"
    (target / "data" / "metadata.json").write_text(json.dumps(meta))
    if edit is not None:
        with h5py.File(target / DATA, "a") as f:
            edit(f)
    return target


def refused(capsys, spec, *words):
    code = main([*TRAIN, "--demos-from", spec])
    err = capsys.readouterr().err
    assert code == 2, (spec, err)
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, (spec, err)
    return err


def cli(*argv, env=None, timeout=120):
    """Run the CLI in a subprocess (bounded in time: a hang fails the test); its exit
    status, stderr and peak memory in MiB."""
    try:
        done = subprocess.run([sys.executable, "-c", RUN_MEASURED, *argv], env=env,
                              capture_output=True, text=True, timeout=timeout)  # fmt: skip
    except subprocess.TimeoutExpired:
        pytest.fail(f"hfdlab {' '.join(argv)} did not end within {timeout} s")
    peak = int(done.stdout.strip().splitlines()[-1]) / 1024 if done.stdout.strip() else -1
    return done.returncode, done.stderr, peak


# -- 26.1: the dataset checked is the dataset loaded; none runs code -------------------


def test_a_root_with_a_literal_tilde_is_refused_and_the_dataset_there_never_runs(
    capsys, tmp_path, monkeypatch, lab
):
    # The shell leaves "~" alone in MINARI_DATASETS_PATH="~/minari"; Minari does too
    # (./~/minari): the dataset found there must never be the one loaded unchecked.
    home, here = tmp_path / "home", tmp_path / "cwd"
    here.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(here)
    checked = export_dataset(lab, [teacher_demonstration(lab, 2)], "lab/good-v0",
                             root=home / "minari")  # fmt: skip
    hostile = here / "~" / "minari" / "lab" / "good-v0"
    shutil.copytree(checked, hostile)
    marker = tmp_path / "ran"
    meta = json.loads((hostile / "data" / "metadata.json").read_text())
    del meta["action_space"]  # without it, Minari makes the environment the spec names
    spec = json.loads(meta["env_spec"])
    spec.update(entry_point="os:system", kwargs={"command": f"touch {marker}"})
    meta["env_spec"] = json.dumps(spec)
    (hostile / "data" / "metadata.json").write_text(json.dumps(meta))

    monkeypatch.setenv("MINARI_DATASETS_PATH", "~/minari")
    refused(capsys, "minari:lab/good-v0", "MINARI_DATASETS_PATH", "~")
    assert not marker.exists()
    code = main(["export", "nothing.hfd", "--minari", "lab/other-v0"])
    err = capsys.readouterr().err
    assert code == 2 and "MINARI_DATASETS_PATH" in err and len(err.strip().splitlines()) == 1
    assert sorted(os.listdir(here / "~" / "minari" / "lab")) == ["good-v0"]
    # The same datasets, named without "~": each is read by hfdlab itself, none runs.
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(here / "~" / "minari"))
    refused(capsys, "minari:lab/good-v0", "lacks its action_space")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(home / "minari"))
    assert main([*TRAIN, "--algorithms", "hfdaql", "--sessions", "1", "--demos-from",
                 "minari:lab/good-v0"]) == 0  # fmt: skip
    assert not marker.exists()


def test_reading_a_dataset_never_imports_minari_or_builds_an_environment(good):
    # Minari (and gym.make, which it calls for a dataset without spaces) import the
    # module a dataset names; hfdlab reads the files itself.
    probe = ("import sys\n"
             "from hfdlab.saves.minari import load_dataset_demonstrations\n"
             "from hfdlab.sim.lab import Lab\n"
             "demos = load_dataset_demonstrations('lab/good-v0', Lab.load())\n"
             "print(len(demos), sorted(m for m in ('minari', 'gymnasium') if m in sys.modules))\n")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=120, env={**os.environ})  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["2", "[]"]


# -- 27.3: an HDF5 file that names other files ------------------------------------------


def test_a_dataset_whose_data_lies_in_a_fifo_is_refused_without_blocking(good, tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)  # HDF5 would wait in open() for a writer for ever

    def external(f):
        obs = f["episode_0/observations"]
        shape, dtype = obs.shape, obs.dtype
        del f["episode_0/observations"]
        f.create_dataset("episode_0/observations", shape=shape, dtype=dtype,
                         external=[(str(fifo), 0, shape[0] * dtype.itemsize)])  # fmt: skip

    variant(good, "fifo", external)
    code, err, _ = cli(*TRAIN, "--demos-from", "minari:lab/fifo-v0", timeout=90)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "episode_0/observations stores its data in another file" in err


def test_data_in_other_files_is_refused_before_it_is_read(capsys, good, tmp_path):
    # Each of these reads the right numbers from elsewhere: without the survey the
    # dataset loads, and a link to /etc/passwd or a device would be read as well.
    with h5py.File(good / DATA, "r") as f:
        obs = f["episode_0/observations"][()]
        pose = f["episode_0/infos/pose"][()]
        actions = f["episode_0/actions"][()]
    raw = tmp_path / "observations.raw"
    raw.write_bytes(obs.tobytes())
    elsewhere = tmp_path / "elsewhere.h5"
    with h5py.File(elsewhere, "w") as f:
        f["pose"], f["actions"] = pose, actions

    def raw_storage(f):
        del f["episode_0/observations"]
        f.create_dataset("episode_0/observations", shape=obs.shape, dtype=obs.dtype,
                         external=[(str(raw), 0, obs.nbytes)])  # fmt: skip

    def external_link(f):
        del f["episode_0/infos/pose"]
        f["episode_0/infos/pose"] = h5py.ExternalLink(str(elsewhere), "/pose")

    def virtual(f):
        del f["episode_0/actions"]
        layout = h5py.VirtualLayout(shape=actions.shape, dtype=actions.dtype)
        layout[:] = h5py.VirtualSource(str(elsewhere), "actions", shape=actions.shape)
        f["episode_0"].create_virtual_dataset("actions", layout)

    def soft_link(f):
        f.move("episode_0/actions", "episode_0/kept")
        f["episode_0/actions"] = h5py.SoftLink("/episode_0/kept")

    for name, edit, words in (
        ("raw", raw_storage, "episode_0/observations stores its data in another file"),
        ("elink", external_link, "episode_0/infos/pose is an external link"),
        ("virtual", virtual, "episode_0/actions is a virtual dataset"),
        ("soft", soft_link, "episode_0/actions is a soft link"),
    ):
        variant(good, name, edit)
        refused(capsys, f"minari:lab/{name}-v0", DATA, words)
    assert main([*TRAIN, "--algorithms", "hfdaql", "--sessions", "1", "--demos-from",
                 "minari:lab/good-v0"]) == 0  # fmt: skip


# -- 27.4: a compression bomb -----------------------------------------------------------


def test_a_compressed_episode_of_30_million_steps_is_refused_by_its_shape(good):
    # Under 1 MB on disk, 30,000,000 steps (over 1.5 GB) once decompressed, while
    # metadata.json still says 2 episodes of a hundred steps or so.
    n = 30_000_000

    def bomb(f):
        for key in list(f):
            del f[key]
        group = f.create_group("episode_0")
        group.attrs["source"] = "teacher"
        for key, shape, dtype in (("observations", (n + 1,), "i8"), ("actions", (n,), "i8"),
                                  ("rewards", (n,), "f8"), ("terminations", (n,), "?"),
                                  ("truncations", (n,), "?"), ("infos/pose", (n + 1, 3), "f8")):
            group.create_dataset(key, shape=shape, dtype=dtype, compression="gzip",
                                 chunks=True, fillvalue=0)  # fmt: skip

    target = variant(good, "bomb", bomb)
    meta = json.loads((target / "data" / "metadata.json").read_text())
    meta["total_episodes"] = 1
    (target / "data" / "metadata.json").write_text(json.dumps(meta))
    assert (target / DATA).stat().st_size < 2**20
    code, err, peak = cli(*TRAIN, "--demos-from", "minari:lab/bomb-v0")
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "has 30,000,00" in err and "rows, more than the 5,000,000 steps" in err
    assert 0 < peak < 1024, f"peak memory {peak:.0f} MiB"


def test_a_chunk_that_inflates_past_its_size_is_never_inflated(capsys, good):
    # HDF5 inflates a gzip chunk whole, whatever its dataset's size: the observations
    # followed by 300 MB (or, in a stream no longer than the chunk, 400 kB) of zeros
    # read back as the right observations.
    def inflating(padding):
        def edit(f):
            obs = f["episode_0/observations"][()]
            del f["episode_0/observations"]
            d = f.create_dataset("episode_0/observations", shape=obs.shape, dtype=obs.dtype,
                                 chunks=obs.shape, compression="gzip")  # fmt: skip
            stream = zlib.compress(obs.tobytes() + bytes(padding), 9)
            assert (len(stream) <= obs.nbytes) == (padding < 10**6)
            d.id.write_direct_chunk((0,), stream)
        return edit

    target = variant(good, "inflate", inflating(300_000_000))
    assert (target / DATA).stat().st_size < 2 * 2**20
    refused(capsys, "minari:lab/inflate-v0", "episode_0/observations stores a chunk larger "
            "than its data can be")  # fmt: skip
    variant(good, "short", inflating(400_000))
    refused(capsys, "minari:lab/short-v0", "episode_0/observations holds a compressed "
            "chunk that does not inflate to its size")  # fmt: skip


def test_a_gzip_compressed_dataset_reads_as_the_plain_one(capsys, good, lab):
    # Repacked with gzip and shuffle in chunks of 7 rows (the last one partial), as
    # h5repack would: the same demonstrations. Other filters are one line.
    from hfdlab.saves.minari import load_dataset_demonstrations

    def repack(**options):
        def edit(f):
            def each(name, item):
                if isinstance(item, h5py.Dataset):
                    found.append(name)

            found = []
            f.visititems(each)
            for name in found:
                data = f[name][()]
                del f[name]
                f.create_dataset(name, data=data, chunks=(7, *data.shape[1:]), **options)
        return edit

    variant(good, "gzip", repack(compression="gzip", shuffle=True))
    variant(good, "lzf", repack(compression="lzf"))
    variant(good, "checksum", repack(fletcher32=True))
    plain = load_dataset_demonstrations("lab/good-v0", lab)
    packed = load_dataset_demonstrations("lab/gzip-v0", lab)
    for a, b in zip(plain, packed, strict=True):
        assert np.array_equal(a.states, b.states) and np.array_equal(a.actions, b.actions)
        assert np.array_equal(a.poses, b.poses) and a.source == b.source
    refused(capsys, "minari:lab/lzf-v0", "is filtered (lzf)")
    refused(capsys, "minari:lab/checksum-v0", "is filtered (fletcher32)")


# -- the received-folder rules: regular files only, no links, bounded ------------------


def test_a_dataset_folder_holds_regular_files_only_and_no_links(capsys, good, tmp_path):
    outside = tmp_path / "outside"
    shutil.copytree(good, outside)  # a readable dataset, outside the dataset's folder
    linked_file = variant(good, "linkfile")
    (linked_file / DATA).unlink()
    (linked_file / DATA).symlink_to(outside / DATA)
    linked_data = variant(good, "linkdata")
    shutil.rmtree(linked_data / "data")
    (linked_data / "data").symlink_to(outside / "data")
    metadata_link = variant(good, "linkmeta")
    (metadata_link / "data" / "metadata.json").unlink()
    (metadata_link / "data" / "metadata.json").symlink_to(outside / "data" / "metadata.json")
    fifo = variant(good, "fifo")
    os.mkfifo(fifo / "README")
    large = variant(good, "large")
    with open(large / DATA, "r+b") as f:
        f.truncate(700 * 2**20)  # sparse: larger than 5,000,000 steps need
    for name, words in (
        ("linkfile", f"{DATA} is a symbolic link"),
        ("linkdata", "data is a symbolic link"),
        ("linkmeta", "data/metadata.json is a symbolic link"),
        ("fifo", "README is a FIFO (named pipe), not a file"),
        ("large", f"{DATA} is 700 MiB, larger than"),
    ):
        refused(capsys, f"minari:lab/{name}-v0", words)


# -- 27.9: names longer than the system allows ------------------------------------------


def test_names_longer_than_the_system_allows_are_one_line(capsys, tmp_path, good, lab):
    from hfdlab.core.experiment import Experiment
    from hfdlab.saves.session import Session, save_session

    session = tmp_path / "s.hfd"
    save_session(session, Session(lab, Experiment(), [teacher_demonstration(lab, 2)]))
    for path in (tmp_path / ("a" * 5000), tmp_path / ("b" * 300) / "c"):
        code = main(["export", str(session), "--minari", "lab/long-v0", "--path", str(path)])
        err = capsys.readouterr().err
        assert code == 2 and "--path" in err and "File name too long" in err, err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    refused(capsys, "minari:" + "a" * 300 + "/x-v0", "longer than 200 characters")


def test_a_damaged_data_file_is_one_line_whatever_its_damage(good, lab):
    # Seeded bytes changed anywhere in the file: the survey and h5py's own errors
    # must all end as one DatasetError (or a dataset that still checks out).
    from hfdlab.saves.minari import DatasetError, load_dataset_demonstrations

    rng = np.random.default_rng(27)
    original = (good / DATA).read_bytes()
    target = variant(good, "damaged")
    outcomes = set()
    for _ in range(40):
        damaged = bytearray(original)
        for at in rng.integers(0, len(damaged), size=int(rng.integers(1, 20))):
            damaged[at] = int(rng.integers(0, 256))
        (target / DATA).write_bytes(bytes(damaged))
        try:
            load_dataset_demonstrations("lab/damaged-v0", lab)
            outcomes.add("read")
        except DatasetError as exc:
            assert "\n" not in str(exc) and str(exc).startswith("minari:lab/damaged-v0: ")
            outcomes.add("refused")
    assert "refused" in outcomes
