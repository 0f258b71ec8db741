"""The accuracy study's report: the relative changes and seed statistics quoted in studies/README.md."""
from __future__ import annotations

import pytest

from studies import accuracy_plan, accuracy_results, runner
from studies import accuracy as study
from studies import accuracy_report
from gcf_train.config import preset_names
from studies.runner import ROOT


@pytest.fixture(scope="module")
def accuracy():
    return accuracy_report


def fake_run(data: str, variant: str, seed: int, ade: float, fde: float,
             val_fde: tuple[float, ...] = (0.5, 0.4, 0.45), budget: int = 3) -> dict:
    metrics = {"minADE": ade, "minFDE": fde, "MR-2": 0.1, "MR-3": 0.05, "CVaR-20": 2 * fde}
    cv = {"minADE": 1.0, "minFDE": 2.0, "MR-2": 0.5, "MR-3": 0.3, "CVaR-20": 4.0}
    curve = [{"epoch": i + 1, "minADE": v / 2, "minFDE": v} for i, v in enumerate(val_fde)]
    return {"data": data, "variant": variant, "seed": seed, "epochs": len(val_fde),
            "best_epoch": 1 + val_fde.index(min(val_fde)), "threads": 1, "val_curve": curve,
            "config": {"train": {"epochs": budget}}, "epoch_samples_per_s": [100.0, 300.0, 200.0],
            "test": {variant: metrics, "cv": cv}}


def test_change_against_base_per_scene_and_average(accuracy):
    runs = [fake_run("hotel", "base", 0, 0.20, 0.40), fake_run("hotel", "gcf", 0, 0.18, 0.30),
            fake_run("zara1", "base", 0, 0.10, 0.20), fake_run("zara1", "gcf", 0, 0.11, 0.20)]
    text = accuracy.report(runs)
    gcf_row = next(line for line in text.splitlines() if line.startswith("| GCF |"))
    # hotel -10 % / -25 %, zara1 +10 % / 0 %: average 0 % / -12.5 % over the two scenes.
    assert "-10.0 % / -25.0 %" in gcf_row and "+10.0 % / +0.0 %" in gcf_row
    assert "+0.0 % / -12.5 % (2 of 5 scenes)" in gcf_row
    ours = next(line for line in text.splitlines() if line.startswith("| GCF (ours) |"))
    assert ours.endswith("|  |"), "no ETH/UCY average until all five scenes are in"
    assert "| hotel | GCF | 0.180 | 0.300 | 0.100 | 0.050 | 0.600 | 2/3 | 200 (1) |" in text


def test_synthetic_change_is_paired_by_seed(accuracy):
    base_fde, gcf_fde = (1.0, 2.0, 1.0), (0.9, 1.8, 0.95)  # -10 %, -10 %, -5 %
    runs = [fake_run("synth", "base", s, 1.0, f) for s, f in enumerate(base_fde)]
    runs += [fake_run("synth", "gcf", s, 0.5, f) for s, f in enumerate(gcf_fde)]
    lines = accuracy.report(runs).splitlines()
    row = next(line for line in lines if line.startswith("| GCF | 3 |"))
    header = lines.index(next(line for line in lines if line.startswith("| model | seeds |")))
    assert lines[header].count("|") == lines[header + 1].count("|") == row.count("|")
    assert any(line.startswith("| constant velocity | 1 |  | 1.000 | 2.000 |") for line in lines)
    assert row.startswith("| GCF | 3 | 0.400 ± 0.000 | 0.500 ± 0.000 | 1.217 ± 0.506 |")
    assert row.endswith("| -50.0 ± 0.0 % | -8.3 ± 2.9 % |")


def test_a_scene_gets_a_seed_table_once_it_has_a_second_seed(accuracy):
    runs = [fake_run("zara1", v, 0, 0.2, 0.4) for v in ("gcf", "base")]
    runs += [fake_run("hotel", "base", 0, 0.20, 0.40, (0.5, 0.3)),
             fake_run("hotel", "base", 1, 0.20, 0.50, (0.5, 0.4)),
             fake_run("hotel", "gcf", 0, 0.18, 0.30, (0.3, 0.5)),
             fake_run("hotel", "gcf", 1, 0.22, 0.45, (0.6, 0.4))]  # -25 %, -10 % minFDE
    lines = accuracy.report(runs).splitlines()
    titles = [line for line in lines if "mean ± std over training seeds" in line]
    assert len(titles) == 1 and titles[0].startswith("HOTEL, test")
    rows = lines[lines.index(titles[0]) + 4:]
    # validation minFDE at each run's own best epoch: 0.3 and 0.4 for both models
    assert rows[0] == ("| GCF | 2 | 0.350 ± 0.071 | 0.200 ± 0.028 | 0.375 ± 0.106 "
                       "| 0.100 ± 0.000 | 0.050 ± 0.000 | 0.750 ± 0.212 | +0.0 ± 14.1 % "
                       "| -17.5 ± 10.6 % |")
    assert rows[1].startswith("| Base, TUTR-style | 2 | 0.350 ± 0.071 | 0.200 ± 0.000 |")
    # a variant with more seeds than Base says on how many pairs its change stands
    runs.append(fake_run("hotel", "gcf", 2, 0.2, 0.4))
    lines = accuracy.report(runs).splitlines()
    row = next(line for line in lines if line.startswith("| GCF | 3 |"))
    assert row.endswith("| +0.0 ± 14.1 % (2 paired) | -17.5 ± 10.6 % (2 paired) |")


def target_rows(accuracy, runs: list[dict]) -> dict[str, str]:
    lines = accuracy.report(runs).splitlines()
    table = lines[lines.index("| target | status | evidence |") + 2:]
    rows = table[:next(i for i, line in enumerate(table) if not line.startswith("|"))]
    return {row.split(" | ")[0].lstrip("| "): row for row in rows}


def test_targets_say_met_or_missed_on_every_seed_that_landed(accuracy):
    published = accuracy.PUBLISHED[accuracy.REFERENCE]
    # GCF 0.01 m below the reference on eth, hotel and univ, 0.01 m above on zara1 and zara2
    offsets = {"eth": -.01, "hotel": -.01, "univ": -.01, "zara1": .01, "zara2": .01}
    runs = [fake_run(scene, "gcf", 0, published[scene][0] + d, published[scene][1] + d)
            for scene, d in offsets.items()]
    runs += [fake_run(scene, "base", 0, 1.0, 1.0) for scene in ("eth", "hotel")]
    runs += [fake_run("synth", "base", s, 1.0, 1.0) for s in (0, 1)]
    runs += [fake_run("synth", "gcf", s, 0.95, f) for s, f in ((0, 0.88), (1, 0.92))]
    runs += [fake_run("synth", "g-hid", 0, 1.0, 1.1)]
    rows = target_rows(accuracy, runs)
    average, below, ramp, gain = rows.values()
    assert "**met**" in average and "0.208 / 0.358" in average  # 0.21 / 0.36 less 0.002
    assert "**met**" in below and below.endswith("below on eth, hotel, univ |")
    # -5 % / -10 % paired over two seeds meets exactly; the parts alone are not listed then
    assert "**met**" in ramp and "-5.0 ± 0.0 % / -10.0 ± 2.8 % over 2 paired seeds |" in ramp
    assert "no threshold" in gain and "over 2 scenes" in gain and "(eth 1, hotel 1)" in gain
    runs.append(fake_run("synth", "gcf", 2, 0.95, 0.95))  # seed 2 without a Base: not paired
    runs.append(fake_run("synth", "base", 2, 1.0, 1.0))  # now paired, -5 %: mean -8.3 %
    runs.append(fake_run("zara1", "gcf", 1, 1.0, 1.0))  # zara1's mean goes far above
    average, below, ramp, _ = target_rows(accuracy, runs).values()
    assert "**missed**" in ramp and "over 3 paired seeds" in ramp and "G-HID +10.0 %" in ramp
    assert "**missed**" in average and "zara1 2" in average
    assert "**met**" in below


def test_targets_are_owed_until_every_scene_has_gcf(accuracy):
    rows = target_rows(accuracy, [fake_run("hotel", "gcf", 0, 0.1, 0.1)])
    assert list(rows) == ["ETH/UCY targets"] and "owed" in rows["ETH/UCY targets"]
    assert "eth, univ, zara1, zara2" in rows["ETH/UCY targets"]


def test_convergence_says_why_each_run_stopped_and_what_its_last_epochs_gained(accuracy):
    # 1.0 before the last five epochs, 0.9 in them: a 10 % late gain, to the end of the budget.
    late = fake_run("zara1", "gcf", 0, 0.2, 0.4, (2.0, 1.0, 1.2, 1.1, 1.0, 0.95, 0.9), budget=7)
    # the best (0.8) six epochs before a stop on a plateau: nothing gained late.
    flat = fake_run("zara1", "base", 0, 0.2, 0.4, (1.0, 0.8, *[0.85] * 6), budget=40)
    lines = accuracy.report([flat, late]).splitlines()
    rows = lines[lines.index(next(line for line in lines if line.startswith("| run |"))) + 2:]
    # the late run's first half (3 of 7 epochs) reached 1.0; the flat run stopped before half way
    assert rows[:2] == ["| zara1-gcf-s0 | budget of 7 | 7 | 0.900 | 10.00 % | 10.00 % |",
                        "| zara1-base-s0 | plateau at 8 of 40 | 2 | 0.800 | 0.00 % | 0.00 % |"]


def test_summary_replaces_only_the_generated_block(accuracy, tmp_path, monkeypatch):
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{accuracy.START}\nstale table\n{accuracy.END}\nclosing words\n")
    monkeypatch.setattr(accuracy, "README", readme)
    accuracy.embed_in_readme("| fresh | table |\n", "accuracy-x.md")
    accuracy.embed_in_readme("| fresher | table |\n", "accuracy-y.md")  # idempotent on reruns
    text = readme.read_text()
    assert text.startswith("intro\n") and text.endswith(f"{accuracy.END}\nclosing words\n")
    assert "| fresher | table |" in text and "fresh |" not in text.replace("fresher", "")
    assert "stale" not in text and "accuracy-y.md" in text
    other = tmp_path / "PROJECT.md"  # another README, another block: studies/README.md untouched
    start, end = accuracy.markers("study-targets")
    other.write_text(f"{start}\nold\n{end}\n")
    accuracy.embed_in_readme("| targets |\n", "x.md", block="study-targets", readme=other)
    assert "| targets |" in other.read_text() and readme.read_text() == text


def test_plan_covers_every_variant_and_scene_with_repo_relative_commands():
    plan = accuracy_plan
    from gcf_rt.contract import VARIANTS
    from gcf_train.data.eth_ucy import SCENES

    jobs = plan.plan()
    assert len({job.name for job in jobs}) == len(jobs)
    assert {(job.data, job.variant) for job in jobs} == {
        (data, v) for data in (*SCENES, "synth") for v in VARIANTS}
    order = [job.name for job in jobs]
    # the ramp's ablations come before the other scenes, and every seed-0 GCF/Base pair before
    # any second seed
    assert order[:6] == [f"{data}-{v}-s0" for data in ("synth", "zara1", "hotel")
                         for v in ("gcf", "base")]
    assert set(order[6:8]) == {"synth-g-mae-s0", "synth-g-hid-s0"}
    first_seed = min(i for i, job in enumerate(jobs) if job.seed > 0)
    assert all(f"{s}-{v}-s0" in order[:first_seed] for s in SCENES for v in ("gcf", "base"))
    for job in jobs:
        train, evaluate = plan.commands(job, 1)
        assert train[0] == evaluate[0] == "python"
        assert not any(arg.startswith("/") for arg in train + evaluate)
        assert train[train.index("--config") + 1] in preset_names()


def test_the_study_readme_carries_the_tables_of_the_committed_records(accuracy):
    """A record committed without rerunning `python -m studies.accuracy --summary` fails here."""
    runs = accuracy_results.load_runs()
    if not runs:
        pytest.skip("no study records committed")
    assert accuracy.targets(runs) in accuracy.README.read_text()
    assert accuracy.report(runs) in accuracy.README.read_text()


def test_each_landed_run_is_summarised_by_the_report_code_as_it_is_then(monkeypatch):
    calls = []
    monkeypatch.setattr(study.subprocess, "run", lambda cmd, **kwargs: calls.append((cmd, kwargs)))
    study.summarize_in_fresh_process()
    ((cmd, kwargs),) = calls
    assert cmd[1:] == ["-m", "studies.accuracy", "--summary"] and kwargs["cwd"] == ROOT


def test_a_worker_line_is_one_write_so_parallel_runs_never_interleave(monkeypatch):
    writes = []

    class Recorder:
        def write(self, text: str) -> None:
            writes.append(text)

        def flush(self) -> None:
            pass

    monkeypatch.setattr(runner.sys, "stdout", Recorder())
    runner.say("start zara1-gcf-s1: python -m gcf_train train")
    assert writes == ["start zara1-gcf-s1: python -m gcf_train train\n"]
