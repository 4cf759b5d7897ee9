"""Saved sessions: round trips, a corpus of broken and hostile files, atomic saves,
and re-runs that reproduce bit for bit."""

import io
import json
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hfdlab.core.demo_sets import DemoSet
from hfdlab.core.demonstrations import Demonstration
from hfdlab.core.experiment import Experiment, Results, run_experiment
from hfdlab.core.params import ADHOC_READINGS, COVERAGE_RULES, SPREAD_RULES, Params
from hfdlab.saves import container
from hfdlab.saves.container import SessionError
from hfdlab.saves.rerun import rerun
from hfdlab.saves.session import Session, load_session, save_session

from .conftest import ROOM, make_lab

SMALL = Experiment(episodes=6, sessions=2, demos=2, seed=3, params=Params(max_steps=20_000))


@pytest.fixture(scope="module")
def room():
    return make_lab(ROOM)


@pytest.fixture(scope="module")
def saved(tmp_path_factory, lab):
    results = run_experiment(lab, SMALL)
    path = tmp_path_factory.mktemp("s") / "paper.hfd"
    session = Session.from_results(lab, results)
    session.greedy = results.paths[(0, 0)][:10].copy()
    save_session(path, session)
    return path, session


def assert_same(a: Session, b: Session):
    assert a.lab.map.to_toml() == b.lab.map.to_toml()
    assert a.experiment == b.experiment
    assert len(a.demonstrations) == len(b.demonstrations)
    for x, y in zip(a.demonstrations, b.demonstrations, strict=True):
        assert x.source == y.source
        assert np.array_equal(x.states, y.states) and np.array_equal(x.actions, y.actions)
        assert np.array_equal(x.poses, y.poses)
    assert (a.results is None) == (b.results is None)
    if a.results is not None:
        ra, rb = a.results, b.results
        assert np.array_equal(ra.records, rb.records) and np.array_equal(ra.done, rb.done)
        assert ra.paths.keys() == rb.paths.keys()
        assert all(np.array_equal(ra.paths[k], rb.paths[k]) for k in ra.paths)
        assert len(ra.sets) == len(rb.sets)
        for x, y in zip(ra.sets, rb.sets, strict=True):
            assert (x.index, x.origin, len(x.demonstrations)) == (
                y.index, y.origin, len(y.demonstrations))  # fmt: skip
            assert (x.heuristic is None) == (y.heuristic is None)
            if x.heuristic is not None:
                assert np.array_equal(x.heuristic, y.heuristic)
        assert (ra.evaluation is None) == (rb.evaluation is None)
        if ra.evaluation is not None:
            assert np.array_equal(ra.evaluation, rb.evaluation)
    assert (a.greedy is None) == (b.greedy is None)
    if a.greedy is not None:
        assert np.array_equal(a.greedy, b.greedy)


def test_a_saved_experiment_loads_back_whole(saved):
    path, session = saved
    assert_same(session, load_session(path))


def test_rerun_reproduces_bit_for_bit_and_notices_a_change(saved, tmp_path):
    path, _ = saved
    assert rerun(load_session(path)).identical
    session = load_session(path)
    session.results.records[0, 0, 0, 0] += 1
    outcome = rerun(session)
    assert not outcome.identical and "1 per-episode figures differ" in outcome.differences[0]


finite = st.floats(-1e6, 1e6, allow_nan=False)


@st.composite
def sessions(draw, lab):
    n_sets = draw(st.integers(1, 2))
    per_set = draw(st.integers(0, 3))
    demos = []
    for _ in range(n_sets * per_set):
        n = draw(st.integers(0, 6))
        states = draw(hnp.arrays(np.int64, n, elements=st.integers(0, lab.n_states - 1)))
        actions = draw(hnp.arrays(np.int64, n, elements=st.integers(0, 2)))
        xy = draw(hnp.arrays(np.float64, (n + 1, 2), elements=st.floats(0, 4.0)))
        k = draw(hnp.arrays(np.float64, (n + 1, 1), elements=st.integers(0, 15).map(float)))
        demos.append(Demonstration(states, actions, np.hstack([xy, k]),
                                   draw(st.sampled_from(["teacher", "keyboard"]))))
    algorithms = tuple(draw(st.lists(st.sampled_from(["q", "haql", "hfdaql"]), min_size=1,
                                     max_size=3, unique=True)))  # fmt: skip
    params = Params(alpha=draw(st.floats(0.01, 1.0)), tau=draw(st.floats(0.0, 1.0)),
                    radius=draw(st.integers(0, 9)), max_steps=1000,
                    q0=draw(st.floats(-100, 100)),
                    adhoc_reading=draw(st.sampled_from(list(ADHOC_READINGS))),
                    spread_rule=draw(st.sampled_from(SPREAD_RULES)),
                    spread_blocked=draw(st.booleans()),
                    coverage_rule=draw(st.sampled_from(COVERAGE_RULES)))  # fmt: skip
    episodes = draw(st.integers(1, 4))
    exp = Experiment(algorithms, episodes, draw(st.integers(1, 3)), per_set,
                     draw(st.integers(0, 2**63 - 1)), "fast", params, demo_sets=n_sets,
                     target_coverage=draw(st.sampled_from([None, 0.64, 0.5])),
                     eval_every=draw(st.integers(0, episodes)),
                     eval_episodes=draw(st.integers(1, 3)))  # fmt: skip
    results = None
    if draw(st.booleans()):
        # Results as a run leaves them (what a load checks): figures only for the
        # episodes that ran, a path for exactly the first episodes that ran (of the
        # first demonstration set's sessions), as long as the first episode, turning at
        # most one heading bin per action.
        shape = (len(algorithms), exp.runs, exp.episodes)
        done = draw(hnp.arrays(np.int64, shape[:2], elements=st.integers(0, exp.episodes)))
        steps = draw(hnp.arrays(np.float64, shape, elements=st.integers(1, 1000).map(float)))
        flags = (steps == 1000).astype(np.float64) * draw(
            hnp.arrays(np.float64, shape, elements=st.sampled_from([0.0, 1.0])))
        backoffs = np.floor(steps * draw(hnp.arrays(np.float64, shape,
                                                    elements=st.floats(0.0, 1.0))))
        seconds = draw(hnp.arrays(np.float64, shape, elements=st.floats(0.0, 1e6)))
        returns = draw(hnp.arrays(np.float64, shape, elements=finite))
        records = np.stack([steps, returns, backoffs, seconds, flags], axis=-1)
        records[~(np.arange(exp.episodes) < done[..., None])] = 0.0
        paths = {}
        for a, s in zip(*np.nonzero(done[:, :exp.sessions] > 0), strict=True):
            n = int(records[a, s, 0, 0]) + 1
            turns = draw(hnp.arrays(np.int64, n - 1, elements=st.integers(-1, 1)))
            k = (np.concatenate([[s], turns]).cumsum() % 16).astype(np.float64)
            paths[(int(a), int(s))] = np.column_stack([np.full(n, 1.0), np.full(n, 1.0), k])
        sets = []
        for d in range(n_sets):
            h = None
            if "hfdaql" in algorithms:
                h = draw(hnp.arrays(np.float64, (lab.n_states, 3), elements=st.floats(0, 10)))
            index = draw(st.one_of(st.none(), st.integers(0, 10**6)))
            sets.append(DemoSet(demos[d * per_set:(d + 1) * per_set], index, h, None,
                                draw(st.sampled_from(["teacher", "given", "a.hfd"]))))
        evaluation = None
        if exp.checkpoints:
            evaluation = draw(hnp.arrays(np.float64, (len(algorithms), exp.runs,
                                                      len(exp.checkpoints), exp.eval_episodes,
                                                      5), elements=finite))  # fmt: skip
        results = Results(exp, records, done, paths, sets, evaluation)
    greedy = None
    if draw(st.booleans()):
        greedy = np.array([[2.0, 2.0, 3.0], [2.25, 2.0, 3.0]])
    if results is None:
        exp = Experiment(**{**exp.__dict__, "demo_sets": 1})
    return Session(lab, exp, demos, results, greedy)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_every_field_round_trips(room, tmp_path_factory, data):
    session = data.draw(sessions(room))
    path = tmp_path_factory.mktemp("rt") / "x.hfd"
    save_session(path, session)
    assert_same(session, load_session(path))


# -- broken and hostile files ------------------------------------------------------


def rewrite(src, dst, change=None, drop=(), add=None):
    """Copy a session archive, changing members: change(name, bytes) -> bytes."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if info.filename in drop:
                continue
            data = zin.read(info)
            if change:
                data = change(info.filename, data)
            zout.writestr(info.filename, data)
        for name, data in (add or {}).items():
            zout.writestr(name, data)
    return dst


def refused(path, *words):
    with pytest.raises(SessionError) as info:
        load_session(path)
    message = str(info.value)
    assert message.startswith(str(path)) and "\n" not in message
    for word in words:
        assert word in message
    return message


def npy(array):
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=True)
    return buffer.getvalue()


def manifest_edit(edit):
    def change(name, data):
        if name != "manifest.json":
            return data
        m = json.loads(data)
        edit(m)
        return json.dumps(m).encode()

    return change


def test_truncated_files_are_refused(saved, tmp_path):
    path, _ = saved
    data = path.read_bytes()
    for cut in (0, 10, len(data) // 3, len(data) // 2, len(data) - 30, len(data) - 1):
        bad = tmp_path / f"cut{cut}.hfd"
        bad.write_bytes(data[:cut])
        refused(bad)


def test_flipped_bytes_are_refused_or_harmless(saved, tmp_path):
    path, session = saved
    data = path.read_bytes()
    rng = np.random.default_rng(0)
    for n, at in enumerate(rng.integers(0, len(data), 150)):
        flipped = bytearray(data)
        flipped[at] ^= 0xFF
        bad = tmp_path / f"flip{n}.hfd"
        bad.write_bytes(bytes(flipped))
        try:
            loaded = load_session(bad)
        except SessionError:
            continue
        assert_same(session, loaded)  # the flip hit a byte that carries no data


def test_wrong_magic_and_newer_schema(saved, tmp_path):
    path, _ = saved
    bad = tmp_path / "x.hfd"
    bad.write_bytes(b"PK\x03\x04" + b"\0" * 100)
    refused(bad, "not an hfdlab session")
    refused(rewrite(path, tmp_path / "f.hfd", manifest_edit(lambda m: m.update(format="x"))),
            "wrong format mark")  # fmt: skip
    refused(rewrite(path, tmp_path / "n.hfd", manifest_edit(lambda m: m.update(schema=99))),
            "newer hfdlab (schema 99")  # fmt: skip
    refused(rewrite(path, tmp_path / "z.hfd", manifest_edit(lambda m: m.update(schema=0))),
            "schema 0")  # fmt: skip
    refused(rewrite(path, tmp_path / "m.hfd", drop=("manifest.json",)), "missing manifest.json")


def test_a_zip_bomb_is_refused_before_it_unpacks(tmp_path, monkeypatch):
    bomb = tmp_path / "bomb.hfd"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("manifest.json", b"{" + b" " * (20 * 2**20) + b"}")
        zf.writestr("results/records.npy", bytes(8 * 2**20))
    refused(bomb, "manifest.json is larger than 16 MiB")
    monkeypatch.setattr(container, "MAX_MEMBER_BYTES", 2**20)
    refused(bomb, "would unpack to", "zip bomb")
    monkeypatch.setattr(container, "MAX_MEMBER_BYTES", 64 * 2**20)
    monkeypatch.setattr(container, "MAX_TOTAL_BYTES", 16 * 2**20)
    refused(bomb, "more than a session holds")
    big = tmp_path / "big.hfd"
    with zipfile.ZipFile(big, "w", zipfile.ZIP_STORED) as zf:
        zf.writestr("manifest.json", b"{}")
    # A header that claims more than a session may hold.
    data = bytearray(big.read_bytes())
    central = data.rfind(b"PK\x01\x02")
    data[central + 24:central + 28] = (2**31).to_bytes(4, "little")
    big.write_bytes(bytes(data))
    refused(big)


class Boom:
    """Unpickling this would create a marker file: the test checks it never appears."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_pickles_never_run(saved, tmp_path):
    path, _ = saved
    marker = tmp_path / "pwned"
    payload = np.array([Boom(str(marker))], dtype=object)
    bad = rewrite(path, tmp_path / "p.hfd",
                  lambda name, data: npy(payload) if name.endswith("states.npy") else data)
    refused(bad, "not a plain numpy array")
    raw = rewrite(path, tmp_path / "r.hfd",
                  lambda name, data: pickle.dumps(Boom(str(marker))) if name.endswith(
                      "records.npy") else data)  # fmt: skip
    refused(raw)
    assert not marker.exists()


@pytest.mark.parametrize("member, array, words", [
    ("results/records.npy", np.zeros((3, 2, 6)), "has shape"),
    ("results/records.npy", np.zeros((3, 2, 6, 5), dtype=np.float32), "holds float32"),
    ("results/heuristic.npy", np.full((18_560, 3), np.nan), "NaN"),
    ("results/heuristic.npy", np.zeros((100, 3)), "has shape"),
    ("demonstrations/0/states.npy", None, "outside this map"),
    ("demonstrations/0/poses.npy", None, "outside the room"),
    ("results/done.npy", np.full((3, 2), 7, dtype=np.int64), "counts more episodes"),
])  # fmt: skip
def test_bad_arrays_are_refused(saved, tmp_path, member, array, words):
    path, session = saved
    if array is None and member.endswith("states.npy"):
        array = session.demonstrations[0].states + 10**6
    if array is None and member.endswith("poses.npy"):
        array = session.demonstrations[0].poses.copy()
        array[0, 0] = 99.0
    bad = rewrite(path, tmp_path / "b.hfd", lambda name, data: npy(array) if name == member
                  else data)  # fmt: skip
    refused(bad, member, words)


@pytest.mark.parametrize("edit, words", [
    (lambda m: m.update(map="width = ["), "not valid TOML"),
    (lambda m: m["params"].update(alpha="fast"), "'alpha' must be a float"),
    (lambda m: m["params"].update(gamma=3.0), "out of range: gamma = 3.0"),
    (lambda m: m["params"].update(rm="-rf"), "unknown parameter 'rm'"),
    (lambda m: m["experiment"].update(algorithms=["q", "dqn"]), "algorithms must be among"),
    (lambda m: m["experiment"].update(episodes=True), "'episodes' must be int"),
    (lambda m: m.update(demonstrations=[1, 2]), "sources must be a list"),
    (lambda m: m["results"].update(paths=[[9, 9]]), "names no (algorithm, session)"),
])  # fmt: skip
def test_bad_manifests_are_refused(saved, tmp_path, edit, words):
    path, _ = saved
    refused(rewrite(path, tmp_path / "m.hfd", manifest_edit(edit)), words)


def test_a_manifest_with_nan_is_refused(saved, tmp_path):
    path, _ = saved
    bad = rewrite(path, tmp_path / "nan.hfd",
                  lambda name, data: data.replace(b'"alpha": 0.2', b'"alpha": NaN')
                  if name == "manifest.json" else data)  # fmt: skip
    refused(bad, "not valid JSON")


def test_a_mismatched_map_is_refused(saved, tmp_path, room):
    path, _ = saved
    bad = rewrite(path, tmp_path / "map.hfd", manifest_edit(lambda m: m.update(
        map=room.map.to_toml())))  # fmt: skip
    refused(bad)


def test_a_crash_while_saving_leaves_the_old_file_intact(saved, tmp_path, monkeypatch):
    path, session = saved
    target = tmp_path / "keep.hfd"
    target.write_bytes(path.read_bytes())
    before = target.read_bytes()
    calls = {"n": 0}
    real_save = np.save

    def failing_save(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError("disk full")
        return real_save(*args, **kwargs)

    monkeypatch.setattr(container.np, "save", failing_save)
    with pytest.raises(OSError, match="disk full"):
        save_session(target, session)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["keep.hfd"]  # no half-written file left


def test_saved_files_are_readable_by_others(saved, tmp_path):
    path, session = saved
    target = tmp_path / "share.hfd"
    save_session(target, session)
    assert target.stat().st_mode & 0o044  # not the 0600 of a temporary file


# -- older files and demonstration sources --------------------------------------------------


def test_a_schema_1_file_loads_with_the_new_choices_at_their_defaults(saved, tmp_path):
    """A file written before the open choices, demonstration sets and the evaluation."""
    path, session = saved
    new_experiment = ("demo_sets", "target_coverage", "coverage_tolerance", "eval_every",
                      "eval_episodes", "eval_max_steps")  # fmt: skip
    new_params = ("q0", "adhoc_reading", "spread_rule", "spread_blocked", "coverage_rule")

    def old(m):
        m["schema"] = 1
        for key in new_experiment:
            del m["experiment"][key]
        for key in new_params:
            del m["params"][key]
        del m["demo_sets"]
        del m["results"]["evaluation"]

    loaded = load_session(rewrite(path, tmp_path / "old.hfd", manifest_edit(old)))
    assert loaded.experiment == session.experiment  # the defaults are what it ran with
    (only,) = loaded.results.sets
    assert only.index is None and len(only.demonstrations) == len(session.demonstrations)
    assert np.array_equal(only.heuristic, session.results.heuristic)
    assert only.coverage == session.results.coverage
    assert rerun(loaded).identical


@pytest.mark.parametrize("edit, words", [
    (lambda m: m["params"].update(spread_rule="sideways"), "spread_rule = 'sideways'"),
    (lambda m: m["params"].update(spread_blocked=1), "'spread_blocked' must be a bool"),
    (lambda m: m["params"].update(q0="low"), "'q0' must be a float"),
    (lambda m: m["experiment"].update(demo_sets=2), "must list 2 demonstration sets"),
    (lambda m: m["demo_sets"][0].update(demonstrations=99), "more demonstrations than"),
    (lambda m: m["demo_sets"][0].update(index=-3), "whole number ≥ 0 or null"),
    (lambda m: m["experiment"].update(target_coverage=7.0), "target_coverage = 7.0"),
])  # fmt: skip
def test_bad_new_fields_are_refused(saved, tmp_path, edit, words):
    path, _ = saved
    refused(rewrite(path, tmp_path / "m.hfd", manifest_edit(edit)), words)


def test_demonstrations_from_a_saved_session(saved, lab, room, tmp_path):
    from hfdlab.saves.sources import demonstrations_from

    path, session = saved
    demos = demonstrations_from(str(path), lab)
    assert [d.pairs() for d in demos] == [d.pairs() for d in session.demonstrations]
    with pytest.raises(SessionError, match="recorded on another map") as info:
        demonstrations_from(str(path), room)
    assert "\n" not in str(info.value)
    with pytest.raises(SessionError, match="unknown source 'xyz'"):
        demonstrations_from("xyz:whatever", lab)
    with pytest.raises(SessionError, match="no such file"):
        demonstrations_from(str(tmp_path / "none.hfd"), lab)
    empty = tmp_path / "empty.hfd"
    save_session(empty, Session(lab, Experiment()))
    with pytest.raises(SessionError, match="holds no demonstrations"):
        demonstrations_from(str(empty), lab)


def test_a_run_over_two_sets_with_an_evaluation_reruns_bit_for_bit(lab, tmp_path):
    exp = Experiment(episodes=4, sessions=2, demo_sets=2, params=Params(max_steps=20_000),
                     eval_every=2, eval_episodes=2, eval_max_steps=200)  # fmt: skip
    results = run_experiment(lab, exp)
    path = tmp_path / "two.hfd"
    save_session(path, Session.from_results(lab, results))
    loaded = load_session(path)
    assert [s.index for s in loaded.results.sets] == [s.index for s in results.sets]
    assert np.array_equal(loaded.results.evaluation, results.evaluation)
    assert rerun(loaded).identical
    loaded.results.sets[1].heuristic[0, 0] += 1.0  # the second set's H, as if tampered
    assert "the heuristic differs" in rerun(loaded).differences


# A session that hfdlab wrote before its Experiment was saved by iterating its fields
# (save_session of commit e0944aa, on the test room): every setting away from its
# default where the file can tell them apart, target_coverage None, an evaluation.
WRITTEN_BEFORE = Path(__file__).parent / "data" / "session-schema2.hfd"
WRITTEN_WITH = Experiment(
    algorithms=("hfdaql", "q"), episodes=3, sessions=2, demos=2, seed=7, engine="fast",
    params=Params(alpha=0.25, tau=0.4, radius=3, max_steps=400, q0=0.5, adhoc_reading="wide",
                  spread_rule="turn_back", spread_blocked=True, coverage_rule="strong"),
    demo_sets=1, target_coverage=None, coverage_tolerance=0.05, eval_every=1, eval_episodes=2,
    eval_max_steps=50,
)  # fmt: skip


def test_a_session_written_by_the_previous_code_loads_reruns_and_saves_the_same(tmp_path):
    loaded = load_session(WRITTEN_BEFORE)
    assert loaded.experiment == WRITTEN_WITH
    assert rerun(loaded).identical
    again = tmp_path / "again.hfd"
    save_session(again, loaded)
    with zipfile.ZipFile(WRITTEN_BEFORE) as old, zipfile.ZipFile(again) as new:
        assert new.namelist() == old.namelist()
        for name in old.namelist():  # the manifest byte for byte: the format is unchanged
            assert new.read(name) == old.read(name), name
