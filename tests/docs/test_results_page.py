"""The Results page generator (docs/scripts/results_page.py): its example runs, clear errors
on run directories without results, and the committed page opens with its header."""

from __future__ import annotations

import doctest
import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "docs" / "scripts" / "results_page.py"


def _generator():
    # A docs script, not a package module: loaded from its file, as the docs build runs it.
    spec = importlib.util.spec_from_file_location("results_page", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


generator = _generator()
results_page = generator.results_page


def test_docstring_example_runs():
    result = doctest.testmod(generator, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0


def test_the_committed_page_opens_with_the_generators_header():
    # docs/results.md is regenerated only from runs that are not all in the repository, so
    # its header is kept by hand: it must stay what the generator writes.
    page = (ROOT / "docs" / "results.md").read_text().split("\n\n")
    assert page[:2] == ["# Results", generator.HEADER]
    links = re.findall(r"\]\(([\w-]+\.md)", generator.HEADER)
    assert links and all((ROOT / "docs" / link).is_file() for link in links)


def test_a_directory_without_results_is_named_in_the_error(tmp_path):
    with pytest.raises(ValueError, match=r"summary\.json does not exist"):
        results_page(tmp_path, out=tmp_path / "results.md")
    (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"summary\.json is not valid JSON"):
        results_page(tmp_path, out=tmp_path / "results.md")


#: The saved configs of a run on each task (what Hydra writes to .hydra/config.yaml).
DEFAULT_CONFIG = "scene:\n  world_size: [4.0, 4.0, 1.5]\n  num_plants: 4\nsensor:\n  camera:\n    max_range: 3.0\n"
PAPER_CONFIG = (
    "scene:\n  placement: reference\n  plant_draw: cycle\n"
    "  plants: [VG07_6, VG07_6_more_occ, VG07_6_no_fruits, VG07_6_one_fruit]\n"
    "sensor:\n  camera:\n    range_mode: plane\n"
)


def _comparison(run: Path, config: str = DEFAULT_CONFIG, command: str = "vpp-eval policy=random") -> Path:
    summary = {
        "meta": {"episodes": 2, "steps": 5, "seed": 0, "command": command},
        "policies": {
            "random": {
                "roi_coverage": 0.2,
                "roi_coverage_ci": 0.1,
                "occupied_coverage": 0.3,
                "occupied_coverage_ci": 0.1,
                "roi_auc": 0.1,
                "collisions": 1.0,
                "path_length_m": 3.0,
                "decision_ms": 0.1,
            }
        },
    }
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "config.yaml").write_text(config)
    (run / "summary.json").write_text(json.dumps(summary))
    return run


def test_each_comparison_is_headed_with_its_task_and_only_the_papers_task_shows_the_papers_figures(tmp_path):
    paper = _comparison(tmp_path / "paper", PAPER_CONFIG)
    default = _comparison(tmp_path / "default")
    text = results_page([paper, default], out=tmp_path / "site" / "results.md").read_text()
    on_paper, on_default = text.split("### On the paper's task")[1].split("### On the default task")
    assert "| random | 0.200 ± 0.100" in on_paper and on_paper.rstrip().endswith("| 0.22 / 0.35 |")
    assert "| random | 0.200 ± 0.100" in on_default and "paper (ROI / occupied)" not in on_default


def test_a_custom_task_is_described_by_its_settings(tmp_path):
    config = "scene:\n  placement: reference\n  plants: [VG07_6]\n"
    text = results_page(_comparison(tmp_path / "eval", config), out=tmp_path / "r.md").read_text()
    assert "### On a custom task (a 4 x 4 x 1.5 m world at 0.01 m; plants VG07_6; placement reference; camera" in text
    assert "paper (ROI / occupied)" not in text


def test_a_run_without_its_saved_config_is_named_in_the_error(tmp_path):
    run = _comparison(tmp_path / "eval")
    (run / ".hydra" / "config.yaml").unlink()
    with pytest.raises(ValueError, match=re.escape(str(run / ".hydra" / "config.yaml")) + " does not exist"):
        results_page(run, out=tmp_path / "r.md")


def test_commands_show_project_paths_relative_and_refuse_paths_of_another_machine(tmp_path):
    inside = generator.ROOT / "outputs" / "runs" / "x" / "checkpoints" / "last.pt"
    run = _comparison(tmp_path / "inside", command=f"vpp-eval policy=learned checkpoint={inside}")
    text = results_page(run, out=tmp_path / "r.md").read_text()
    assert "`vpp-eval policy=learned checkpoint=outputs/runs/x/checkpoints/last.pt`" in text
    elsewhere = _comparison(tmp_path / "elsewhere", command="vpp-eval policy=learned checkpoint=/mnt/runs/last.pt")
    with pytest.raises(ValueError, match=r"names /mnt/runs/last\.pt, a path outside the project") as error:
        results_page(elsewhere, out=tmp_path / "r2.md")
    assert str(elsewhere) in str(error.value) and not (tmp_path / "r2.md").exists()


def _study(run: Path, config: str) -> Path:
    cell = {"roi_coverage": 0.5, "roi_coverage_ci": 0.1}
    study = {
        "meta": {"episodes": 2, "steps": 5, "seed": 0, "plants": [2, 4], "command": "vpp-eval plants=[2,4]"},
        "generalisation": {"random": {"2": cell, "4": cell}},
    }
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "config.yaml").write_text(config)
    (run / "generalisation.json").write_text(json.dumps(study))
    return run


def test_the_papers_table_i_row_is_printed_only_beside_a_study_on_its_task(tmp_path):
    studies = [_study(tmp_path / "paper", PAPER_CONFIG), _study(tmp_path / "default", DEFAULT_CONFIG)]
    text = results_page(_comparison(tmp_path / "eval"), study=studies, out=tmp_path / "r.md").read_text()
    table_i = text.split("(the paper's Table I)")[1]
    on_paper, on_default = table_i.split("### On the paper's task")[1].split("### On the default task")
    assert (
        "| random | 0.500 ± 0.100 | 0.500 ± 0.100 |" in on_paper
        and "| paper (learned, eps 0.15) | 0.745 | 0.726 |" in on_paper
    )
    assert "| random | 0.500 ± 0.100" in on_default and "paper (learned" not in on_default


def _stopped_training_run(train: Path, config: str) -> Path:
    """A vpp-train run directory killed at 35,000 frames: a checkpoint, no summary.json."""
    import torch

    (train / "checkpoints").mkdir(parents=True)
    (train / ".hydra").mkdir()  # config.yaml: the task and the budget
    (train / ".hydra" / "config.yaml").write_text(config)
    (train / ".hydra" / "overrides.yaml").write_text("- experiment=paper\n- policy=[learned,random]\n")
    torch.save({"frames": 35000, "agent": {"episodes": 116}, "wall_s": 7000.0}, train / "checkpoints" / "last.pt")
    return train


def test_a_stopped_training_run_is_described_from_its_last_checkpoint(tmp_path):
    train = _stopped_training_run(tmp_path / "train", "seed: 0\ntrain:\n  total_frames: 450000\n")
    page = results_page(_comparison(tmp_path / "eval"), training=train, out=tmp_path / "site" / "results.md")
    text = page.read_text()
    assert "`vpp-train experiment=paper 'policy=[learned,random]'`" in text  # overrides quoted for a shell
    assert "35000 (stopped there: the run's budget was 450000" in text
    assert "- episodes: 116" in text and "- wall time (h): 1.94" in text
    assert "- frames per second (collection and learning): 5.0" in text  # its frames over its wall time


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ("seed: 0\ntrain:\n  log_every: 1000\n", "has no key train.total_frames"),
        ("seed: 0\n", "has no key train.total_frames"),
        ("train:\n  total_frames: lots\n", "train.total_frames is 'lots'"),
        ("train: [unclosed\n", "is not valid YAML"),
    ],
)
def test_a_training_config_without_its_budget_names_the_file_and_key(tmp_path, config, message):
    train = _stopped_training_run(tmp_path / "train", config)
    with pytest.raises(ValueError, match=re.escape(str(train / ".hydra" / "config.yaml"))) as error:
        results_page(_comparison(tmp_path / "eval"), training=train, out=tmp_path / "r.md")
    assert message in str(error.value)


def test_a_finished_training_run_does_not_need_its_budget(tmp_path):
    train = _stopped_training_run(tmp_path / "train", "seed: 0\n")
    summary = {"frames": 40, "episodes": 2, "wall_s": 3600.0, "fps": 2.5, "machine": "x86_64, 2 CPUs"}
    (train / "summary.json").write_text(json.dumps(summary))
    text = results_page(_comparison(tmp_path / "eval"), training=train, out=tmp_path / "r.md").read_text()
    assert "- frames (environment steps): 40\n" in text and "- wall time (h): 1.0" in text
    assert "- machine: x86_64, 2 CPUs" in text
    # the run is named so that its rows (``..., run train``) can be found; outside the project by name only
    assert "- run directory: `train`\n" in text and str(tmp_path) not in text


def test_a_validated_training_run_names_its_best_checkpoint_and_the_arms_p3d_setting(tmp_path):
    config = (
        "env:\n  reach:\n    pole: [1.2, 1.2]\ntrain:\n  total_frames: 450000\n"
        "validation:\n  episodes: 8\n  steps: 300\n  seed: 2000\n"
    )
    train = _stopped_training_run(tmp_path / "train", config)
    (train / "checkpoints" / "best.json").write_text(json.dumps({"frames": 20000, "score": 0.2813}))
    text = results_page(_comparison(tmp_path / "eval"), training=train, out=tmp_path / "r.md").read_text()
    assert "### On the arm's setting in the P3D env\n" in text
    assert (
        "- kept as `checkpoints/best.pt`: the 20,000-frame checkpoint, its greedy policy's ROI coverage 0.281 of "
        "observable cells on its validation episodes (8 episodes, 300 steps, seed 2000)"
    ) in text
    summary = {"frames": 40000, "episodes": 66, "wall_s": 1125.0, "best": {"frames": 10000, "score": 0.25}}
    (train / "summary.json").write_text(json.dumps(summary))  # a finished run: its summary's record
    text = results_page(_comparison(tmp_path / "eval2"), training=train, out=tmp_path / "r.md").read_text()
    assert "the 10,000-frame checkpoint, its greedy policy's ROI coverage 0.250" in text


def test_a_training_run_that_did_not_validate_names_no_best_checkpoint(tmp_path):
    train = _stopped_training_run(tmp_path / "train", "seed: 0\ntrain:\n  total_frames: 450000\n")
    text = results_page(_comparison(tmp_path / "eval"), training=train, out=tmp_path / "r.md").read_text()
    assert "best.pt" not in text


def _arm_run(run: Path, labels: list[str], seed: int = 0, covered: float = 0.1) -> Path:
    from vpp.evaluation.fruits import FRUIT_KEYS

    figures = {k: covered for k in FRUIT_KEYS} | {f"{k}_ci": 0.01 for k in FRUIT_KEYS}
    figures |= {"sim_time": 60.0, "collisions": 3.0}
    summary = {
        "meta": {"episodes": 2, "steps": 5, "seed": seed, "command": f"vpp-eval env=arm policy={labels[0]}"},
        "policies": {label: figures for label in labels},
    }
    if any(label.startswith("learned") for label in labels):  # vpp-eval records the checkpoint of learned rows
        summary["meta"]["checkpoint"] = {"source": "outputs/runs/p3d/last.pt", "frames": 80000, "wall_s": 1800.0}
    run.mkdir()
    (run / "summary.json").write_text(json.dumps(summary))
    # steps.csv as vpp-eval writes it in the arm env: 2 trials x 5 steps of 12 s each
    columns = ["sim_time", *FRUIT_KEYS]
    lines = [",".join(["policy", "episode", "step", *columns])]
    for label in labels:
        for e in range(2):
            for t in range(1, 6):
                values = [12.0 * t] + [covered * t / 5] * len(FRUIT_KEYS)
                lines.append(",".join([f'"{label}"', str(e), str(t), *map(str, values)]))
    (run / "steps.csv").write_text("\n".join(lines) + "\n")
    return run


def test_arm_runs_of_the_same_trials_are_joined_and_others_refused(tmp_path):
    old = _arm_run(tmp_path / "old", ["rvp", "random"], covered=0.1)
    new = _arm_run(tmp_path / "new", ["learned (eps 0.15)", "learned (eps 0.15), masked"], covered=0.3)
    text = results_page(_comparison(tmp_path / "eval"), arm=[old, new], out=tmp_path / "r.md").read_text()
    arm = text.split("## The robot-arm experiment")[1]
    assert "| rvp | 0.100" in arm and "| random | 0.100" in arm
    assert "| learned (eps 0.15) | 0.300" in arm and "| learned (eps 0.15), masked | 0.300" in arm
    assert "`vpp-eval env=arm policy=rvp`, `vpp-eval env=arm policy=learned (eps 0.15)`" in arm
    assert "*learned* rows: checkpoint `outputs/runs/p3d/last.pt`, 80,000 frames, 0.50 h of training." in arm
    # the fruit plot is redrawn from both runs' steps: every row of the table is in it
    assert "The plot shows the first run only" not in arm
    assert (tmp_path / "images" / "results" / "fruits.png").stat().st_size > 10_000
    other = _arm_run(tmp_path / "other", ["greedy_gain"], seed=1)
    with pytest.raises(ValueError, match="ran other episodes"):
        results_page(tmp_path / "eval", arm=[old, other], out=tmp_path / "r.md")


def test_the_arm_table_reads_each_fruit_metric_over_simulated_time(tmp_path):
    # a run made before vpp-eval reported the areas: they come from its steps.csv (values
    # 0.02 t at 12 t seconds, t = 1..5, a 60-s budget: 0.02 x 12 x (1 + 2 + 3 + 4) / 60 = 0.04)
    run = _arm_run(tmp_path / "arm", ["rvp"], covered=0.1)
    (run / ".hydra").mkdir()
    (run / ".hydra" / "config.yaml").write_text("env:\n  type: arm\n  arm:\n    time_budget: 60.0\n")
    comparison = _comparison(tmp_path / "eval")
    arm = results_page(comparison, arm=run, out=tmp_path / "r.md").read_text()
    arm = arm.split("## The robot-arm experiment")[1]
    assert "its area over 60 s" in arm
    assert "| rvp | 0.100 ± 0.010 | 0.040 ± 0.000 | 0.100 ± 0.010 | 0.040 ± 0.000 |" in arm
    assert "| 60 | 5 | 3 |" in arm  # simulated seconds, steps until done, collisions
    # a run that reports them is shown as it reports them
    summary = json.loads((run / "summary.json").read_text())
    summary["policies"]["rvp"] |= {"fruit_covered_volume_time_auc": 0.5, "fruit_covered_volume_time_auc_ci": 0.1}
    summary["policies"]["rvp"] |= {"fruit_roi_percentage_time_auc": 0.6, "fruit_roi_percentage_time_auc_ci": 0.1}
    summary["policies"]["rvp"]["steps_taken"] = 4.0
    (run / "summary.json").write_text(json.dumps(summary))
    arm = results_page(comparison, arm=run, out=tmp_path / "r.md").read_text()
    assert "| rvp | 0.100 ± 0.010 | 0.500 ± 0.100 | 0.100 ± 0.010 | 0.600 ± 0.100 |" in arm
    assert "| 60 | 4 | 3 |" in arm


def test_arm_runs_with_the_same_policy_label_are_refused_naming_it_and_both_runs(tmp_path):
    # Two rows of one label (say, an old and a new checkpoint): neither may replace the other unseen.
    old = _arm_run(tmp_path / "old", ["learned (eps 0.15)", "rvp"], covered=0.1)
    new = _arm_run(tmp_path / "new", ["learned (eps 0.15)", "learned (eps 0.15), masked"], covered=0.3)
    with pytest.raises(ValueError, match=r"'learned \(eps 0\.15\)") as error:
        results_page(_comparison(tmp_path / "eval"), arm=[old, new], out=tmp_path / "r.md")
    assert str(old) in str(error.value) and str(new) in str(error.value)
    assert not (tmp_path / "r.md").exists()  # refused before the page is written


def test_the_command_line_writes_the_page(tmp_path, capsys):
    out = tmp_path / "site" / "results.md"
    generator.main([str(_comparison(tmp_path / "eval")), "--out", str(out), "--remark", "Two runs shared the cores."])
    assert capsys.readouterr().out.strip() == str(out)
    text = out.read_text()
    assert text.startswith("# Results\n\n" + generator.HEADER)
    assert '!!! note "About these runs"\n    Two runs shared the cores.\n' in text


def _with_rows(run: Path, labels: list[str], roi: float, checkpoint: dict | None = None) -> Path:
    """Give a comparison run these rows, each with ``roi`` coverage, and a ``steps.csv`` of
    2 episodes x 5 steps whose last step holds it (as vpp-eval writes them)."""
    summary = json.loads((run / "summary.json").read_text())
    row = summary["policies"]["random"] | {"roi_coverage": roi}
    summary["policies"] = {label: row for label in labels}
    if checkpoint is not None:
        summary["meta"]["checkpoint"] = checkpoint
    (run / "summary.json").write_text(json.dumps(summary))
    lines = ["policy,episode,step,roi,occupied,roi_observable,occupied_observable"]
    for label in labels:
        lines += [f'"{label}",{e},{t},0,0,{roi * t / 5},{0.3 * t / 5}' for e in range(2) for t in range(1, 6)]
    (run / "steps.csv").write_text("\n".join(lines) + "\n")
    return run


def _drawn_curves(monkeypatch) -> dict:
    """What the page's coverage plots draw: ROI curve per row label, filled as they are drawn."""
    import vpp.viz

    drawn = {}
    real = vpp.viz.plot_coverage_curves

    def spy(curves, path=None, title=None):
        drawn.update({label: by_key["roi_observable"] for label, by_key in curves.items()})
        return real(curves, path, title)

    monkeypatch.setattr(vpp.viz, "plot_coverage_curves", spy)
    return drawn


def test_two_checkpoints_on_the_same_episodes_get_rows_named_by_their_frames(tmp_path, monkeypatch):
    source = str(generator.ROOT / "outputs" / "runs" / "abs" / "checkpoints")
    early = {"source": f"{source}/frames_60000.pt", "frames": 60000, "wall_s": 1800.0}
    late = {"source": f"{source}/last.pt", "frames": 450000, "wall_s": 9000.0}
    labels = ["learned (eps 0.15), masked"]
    first = _with_rows(_comparison(tmp_path / "a", command="vpp-eval policy=learned"), labels, 0.8, early)
    second = _with_rows(_comparison(tmp_path / "b", command="vpp-eval policy=learned"), labels, 0.7, late)
    drawn = _drawn_curves(monkeypatch)
    text = results_page([first, second], out=tmp_path / "site" / "results.md").read_text()
    assert "| learned (eps 0.15), masked, 60,000 frames | 0.800" in text
    assert "| learned (eps 0.15), masked, 450,000 frames | 0.700" in text
    assert text.count("*learned* rows: checkpoint") == 2
    # each curve is read from its own run's steps.csv, where the row has its plain label
    late_curve = drawn["learned (eps 0.15), masked, 450,000 frames"]
    assert float(late_curve[0, -1]) == pytest.approx(0.7)
    # one checkpoint evaluated twice still may not make two rows of one label
    again = _with_rows(_comparison(tmp_path / "c", command="vpp-eval policy=learned"), labels, 0.7, late)
    with pytest.raises(ValueError, match="450,000 frames"):
        results_page([second, again], out=tmp_path / "again.md")


def test_two_runs_trained_to_the_same_budget_get_rows_named_by_their_runs_and_keep_the_papers_figure(tmp_path):
    # the reference's unmasked agent and the masked one, both at 450,000 frames, on the paper's task
    runs = generator.ROOT / "outputs" / "runs"
    masked = {"source": f"{runs}/abs450k/checkpoints/last.pt", "frames": 450000, "wall_s": 9000.0}
    reference = {"source": f"{runs}/ref450k/checkpoints/last.pt", "frames": 450000, "wall_s": 9500.0}
    labels = ["learned (eps 0.15)"]
    first = _with_rows(_comparison(tmp_path / "a", PAPER_CONFIG, "vpp-eval policy=learned"), labels, 0.6, masked)
    second = _with_rows(_comparison(tmp_path / "b", PAPER_CONFIG, "vpp-eval policy=learned"), labels, 0.7, reference)
    text = results_page([first, second], out=tmp_path / "site" / "results.md").read_text()
    assert "| learned (eps 0.15), 450,000 frames, run abs450k | 0.600" in text
    # the paper's agent was evaluated this way (epsilon 0.15, unmasked): its figures stay beside the row
    row = next(line for line in text.splitlines() if "run ref450k | 0.700" in line)
    assert row.rstrip().endswith("| 0.73 / 0.85 |")


def test_runs_of_one_task_make_one_table_of_the_picked_rows_and_its_plot_shows_exactly_them(tmp_path, monkeypatch):
    # the baselines of an earlier run beside a new checkpoint's learned rows
    old = _with_rows(_comparison(tmp_path / "old"), ["learned (eps 0.15)", "random", "rvp"], roi=0.4)
    trained = {"source": str(generator.ROOT / "outputs" / "runs" / "abs" / "checkpoints" / "last.pt")}
    trained |= {"frames": 450000, "episodes": 1500, "wall_s": 3 * 3600.0, "machine": "x86_64, 2 CPUs"}
    new = _with_rows(
        _comparison(tmp_path / "new", command="vpp-eval policy=learned"), ["learned (eps 0.15)"], 0.9, trained
    )
    drawn = _drawn_curves(monkeypatch)
    out = tmp_path / "site" / "results.md"
    text = results_page([f"{old}::random,rvp", new], out=out).read_text()
    table = text.split("### On the default task")[1]
    assert table.count("### ") == 0 and "| random | 0.400" in table and "| rvp | 0.400" in table
    assert "| learned (eps 0.15) | 0.900" in table and "| learned (eps 0.15) | 0.400" not in table
    assert "`vpp-eval policy=random` (its random, rvp rows), `vpp-eval policy=learned`" in table
    assert (
        "*learned* rows: checkpoint `outputs/runs/abs/checkpoints/last.pt`, 450,000 frames, 3.00 h of training"
        " on x86_64, 2 CPUs." in table
    )
    # the plot is redrawn from the steps of the table's rows only, the new checkpoint's curve among them
    assert list(drawn) == ["random", "rvp", "learned (eps 0.15)"]
    assert drawn["learned (eps 0.15)"].shape == (2, 5) and float(drawn["learned (eps 0.15)"][0, -1]) == pytest.approx(
        0.9
    )
    assert (out.parent / "images" / "results" / "coverage_default_task.png").stat().st_size > 5_000
    # two runs of one checkpoint name it once
    twice = _with_rows(
        _comparison(tmp_path / "again", command="vpp-eval policy=learned"), ["learned, masked"], 0.9, trained
    )
    again = results_page([new, twice], out=tmp_path / "again.md").read_text()
    assert again.count("*learned* rows: checkpoint") == 1


def test_learned_rows_of_a_run_that_recorded_no_checkpoint_are_named_from_its_command(tmp_path):
    # runs made before vpp-eval recorded meta.checkpoint: the checkpoint their command names
    run = _with_rows(
        _comparison(tmp_path / "eval", command="vpp-eval policy=learned checkpoint=pretrained"), ["learned"], 0.5
    )
    from vpp.pretrained import read_policy

    frames = read_policy()["trained"]["frames"]
    text = results_page(run, out=tmp_path / "r.md").read_text()
    assert f"*learned* rows: checkpoint `pretrained`, {frames:,} frames, " in text
    silent = _with_rows(_comparison(tmp_path / "silent", command="vpp-eval policy=learned"), ["learned"], 0.5)
    with pytest.raises(ValueError, match="has learned rows but names no checkpoint"):
        results_page(silent, out=tmp_path / "r2.md")


@pytest.mark.parametrize(
    ("pick", "message"),
    [("::greedy_gain", r"has no rows of \['greedy_gain'\] \(its policies: \['random'\]\)"), ("::", "names no policy")],
    ids=["absent policy", "nothing picked"],
)
def test_a_bad_pick_of_rows_is_refused_naming_the_run(tmp_path, pick, message):
    run = _comparison(tmp_path / "eval")
    with pytest.raises(ValueError, match=message) as error:
        results_page(f"{run}{pick}", out=tmp_path / "r.md")
    assert str(run) in str(error.value) and not (tmp_path / "r.md").exists()


def test_two_runs_of_one_task_with_a_row_of_the_same_label_are_refused(tmp_path):
    first, second = _comparison(tmp_path / "first"), _comparison(tmp_path / "second")
    with pytest.raises(ValueError, match=r"policy 'random' is in both"):
        results_page([first, second], out=tmp_path / "r.md")
    assert not (tmp_path / "r.md").exists()


def test_the_arm_fruit_plot_shows_exactly_the_tables_rows_against_the_runs_time_budget(tmp_path, monkeypatch):
    old = _arm_run(tmp_path / "old", ["rvp", "random"], covered=0.1)
    (old / ".hydra").mkdir()
    (old / ".hydra" / "config.yaml").write_text("env:\n  type: arm\n  arm:\n    time_budget: 60.0\n")
    new = _arm_run(tmp_path / "new", ["learned (eps 0.15), masked"], covered=0.3)
    import vpp.viz

    drawn = {}
    real = vpp.viz.plot_fruit_curves

    def spy(curves, path=None, title=None, time_limit=None):
        drawn.update(labels=list(curves), time_limit=time_limit, title=title)
        drawn["clock"] = curves["rvp"]["sim_time"]
        return real(curves, path, title, time_limit)

    monkeypatch.setattr(vpp.viz, "plot_fruit_curves", spy)
    text = results_page(_comparison(tmp_path / "eval"), arm=[f"{old}::rvp", new], out=tmp_path / "r.md").read_text()
    arm = text.split("## The robot-arm experiment")[1]
    assert "| rvp |" in arm and "| random |" not in arm and "| learned (eps 0.15), masked | 0.300" in arm
    assert drawn["labels"] == ["rvp", "learned (eps 0.15), masked"] and drawn["time_limit"] == 60.0
    assert drawn["title"] == "2 trials of 60 s, arm env" and drawn["clock"].shape == (2, 5)
