"""The open-choices preset: every open choice of the reproduction, one at a time
against its default, and the sensitivity table it prints."""

from dataclasses import replace

import numpy as np
from scipy import stats as scipy_stats

from hfdlab.core.experiment import run_experiment
from hfdlab.core.params import ADHOC_READINGS, COVERAGE_RULES, SPREAD_RULES, Experiment, Params
from hfdlab.core.sweep import PRESETS
from hfdlab.core.sweep_report import sensitivity
from hfdlab.core.sweep_store import Store
from hfdlab.tui.cli import main


def test_the_preset_holds_every_open_choice_with_its_default_first():
    preset = PRESETS["open-choices"]
    designs = {axes[0][0]: axes[0][1] for axes in preset.designs}
    assert all(len(axes) == 1 for axes in preset.designs)
    default = Params()
    for key, values in designs.items():
        assert values[0] == getattr(default, key), key
    assert set(designs["adhoc_reading"]) == set(ADHOC_READINGS)
    assert set(designs["spread_rule"]) == set(SPREAD_RULES)
    assert set(designs["coverage_rule"]) == set(COVERAGE_RULES)
    assert set(designs["spread_blocked"]) == {False, True}
    assert len(designs["q0"]) >= 2
    assert preset.demo_sets >= 20 and preset.target_coverage == 0.64


def test_a_tiny_open_choices_sweep_prints_each_choice_against_its_default(capsys, tmp_path, lab):
    store = tmp_path / "store"
    code = main(["sweep", "--preset", "open-choices", "--episodes", "12", "--sessions", "2",
                 "--demo-sets", "2", "--store", str(store), "--quiet", "--no-plots",
                 "--workers", "1"])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0, err
    said = " ".join(out.split())
    assert "what each choice does to the steps per episode" in said
    for option in ("-10", "points", "wide", "turn_back", "true", "strong", "visited",
                   "arc (default)", "same_action (default)"):  # fmt: skip
        assert option in said, option
    rows = sensitivity(Store.read(store))
    by = {(r.key, r.value, r.algorithm): r for r in rows}
    # Only the algorithms a choice reaches: the spreading is HfDAQL's, Q₀ everyone's.
    assert {a for k, _, a in by if k == "spread_rule"} == {"hfdaql"}
    assert {a for k, _, a in by if k == "adhoc_reading"} == {"haql"}
    assert {a for k, _, a in by if k == "q0"} == {"q", "haql", "hfdaql"}
    # The ratio is the option's IQM over the default's, on the records hfdlab train gives.
    exp = Experiment(algorithms=("haql",), episodes=12, sessions=2, demo_sets=2)
    default = run_experiment(lab, exp)
    wide = run_experiment(lab, replace(exp, params=replace(exp.params, adhoc_reading="wide")))

    def early_iqm(results):
        return scipy_stats.trim_mean(results.field("steps")[0, :, :10].mean(axis=1), 0.25)

    row = by[("adhoc_reading", "wide", "haql")]
    assert row.early.value == early_iqm(wide)
    assert row.early_ratio.value == early_iqm(wide) / early_iqm(default)
    assert row.early_ratio.low <= row.early_ratio.value <= row.early_ratio.high
    assert f"×{row.early_ratio.value:.2f} [" in out
    # What coverage counts changes the coverage, not the runs: the same demonstrations.
    any_, visited = by[("coverage_rule", "any", "hfdaql")], by[("coverage_rule", "visited",
                                                                  "hfdaql")]  # fmt: skip
    assert visited.early_ratio.value == 1.0 and visited.coverage < any_.coverage
    assert np.isclose(any_.coverage, by[("q0", 0.0, "hfdaql")].coverage)
