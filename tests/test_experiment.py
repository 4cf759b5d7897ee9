"""The one live-records accumulator (core.experiment.LiveRecords) that the training
screen, `hfdlab train`'s progress bars, the replay's re-run and a sweep's cells all
gather their chunks with: whatever sizes and interleaving the chunks come in, it
holds what run_experiment returns, bit for bit."""

import io
import threading

import numpy as np
import pytest

from hfdlab.core.experiment import LiveRecords, run_experiment
from hfdlab.core.params import Experiment, Params

EXP = Experiment(episodes=40, sessions=2, demo_sets=2, eval_every=20,
                 params=Params(max_steps=3000))  # fmt: skip


@pytest.fixture(scope="module")
def whole(lab):
    return run_experiment(lab, EXP, workers=2)


def _chunks(records: np.ndarray, rng: np.random.Generator) -> list[tuple[int, np.ndarray]]:
    """A run's records cut at random places, as (first episode, chunk)."""
    cuts = sorted(rng.choice(np.arange(1, len(records)), rng.integers(0, 8), replace=False))
    bounds = [0, *cuts, len(records)]
    return [(a, records[a:b]) for a, b in zip(bounds, bounds[1:], strict=False)]


@pytest.mark.parametrize("seed", range(5))
def test_chunks_of_any_sizes_in_any_interleaving_give_run_experiments_records(whole, seed):
    rng = np.random.default_rng(seed)
    finished = {}
    live = LiveRecords(EXP, whole.sets, finished=lambda a, g, r: finished.setdefault((a, g), r))
    queues = {(a, g): _chunks(whole.records[a, g], rng)
              for a in range(len(EXP.algorithms)) for g in range(EXP.runs)}  # fmt: skip
    while queues:  # a run's chunks in their order, the runs mixed at random
        key = list(queues)[rng.integers(len(queues))]
        first, chunk = queues[key].pop(0)
        live(*key, first, chunk)
        if not queues[key]:
            del queues[key]
    got = live.results()
    assert np.array_equal(got.records, whole.records)
    assert np.array_equal(got.done, whole.done)
    assert got.experiment == whole.experiment and got.sets == whole.sets
    assert live.episodes() == live.total == whole.done.sum()
    assert live.by_algorithm() == {a: EXP.runs * EXP.episodes for a in EXP.algorithms}
    assert sorted(finished) == sorted(np.ndindex(len(EXP.algorithms), EXP.runs))
    for (a, g), records in finished.items():
        assert np.array_equal(records, whole.records[a, g])


def test_as_run_experiments_on_chunk_it_holds_the_run_even_a_stopped_one(lab, whole):
    live = LiveRecords(EXP)
    run_experiment(lab, EXP, workers=2, on_chunk=live)
    assert np.array_equal(live.results().records, whole.records)
    # Stopped after a few chunks: it holds what the stopped run's Results hold.
    cancel, seen = threading.Event(), []
    stopped = LiveRecords(EXP)

    def on_chunk(a, g, first, records):
        stopped(a, g, first, records)
        seen.append(1)
        if len(seen) == 5:
            cancel.set()

    part = run_experiment(lab, EXP, workers=2, on_chunk=on_chunk, cancel=cancel)
    assert not part.complete
    assert np.array_equal(stopped.results().records, part.records)
    assert np.array_equal(stopped.results().done, part.done)
    assert stopped.episodes() == part.done.sum() < stopped.total


def test_a_chunk_out_of_its_runs_order_is_refused(whole):
    live = LiveRecords(EXP)
    live(0, 0, 0, whole.records[0, 0, :1])
    with pytest.raises(ValueError, match="from episode 5, after 1 episodes"):
        live(0, 0, 5, whole.records[0, 0, 5:10])


def test_hfdlab_trains_bars_count_every_run_of_every_set_and_give_run_experiments_results(lab):
    """`hfdlab train`'s progress bars count through the accumulator: each reaches all
    the runs (sessions × demonstration sets) × episodes; the results are unchanged."""
    from rich.console import Console

    from hfdlab.tui.train_view import run_with_progress

    out = io.StringIO()
    exp = Experiment(episodes=30, sessions=2, demo_sets=2, params=Params(max_steps=3000))
    results = run_with_progress(Console(file=out, width=100), lab, exp)
    bars = [line.split() for line in out.getvalue().splitlines() if "episodes" in line][:3]
    assert [b[-3] for b in bars] == ["120/120"] * 3
    assert np.array_equal(results.records, run_experiment(lab, exp, workers=2).records)
