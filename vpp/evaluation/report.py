"""The docs' "Results" page, generated from ``vpp-eval`` run directories.

Every number on the page comes from a run's ``summary.json`` (or a generalisation study's
``generalisation.json``), printed beside the command that produced it (``vpp-eval``
records it in ``meta.command``) and beside the paper's figures; the run's coverage plot
is copied next to the page. Regenerate after a new evaluation:

    python -m vpp.evaluation.report outputs/eval/<run> [--study outputs/eval/<study run>] \\
        [--training outputs/train/<run>] [--arm outputs/eval/<arm run>] --out docs/results.md

>>> import json, tempfile, pathlib
>>> run = pathlib.Path(tempfile.mkdtemp())
>>> summary = {"meta": {"episodes": 2, "steps": 5, "seed": 0, "command": "vpp-eval policy=random"},
...            "policies": {"random": {"roi_coverage": 0.2, "roi_coverage_ci": 0.1, "occupied_coverage": 0.3,
...                                    "occupied_coverage_ci": 0.1, "roi_auc": 0.1, "collisions": 1.0,
...                                    "path_length_m": 3.0, "decision_ms": 0.1}}}
>>> _ = (run / "summary.json").write_text(json.dumps(summary))
>>> page = results_page(run, out=run / "site" / "results.md")
>>> "vpp-eval policy=random" in page.read_text() and "| random | 0.200 ± 0.100" in page.read_text()
True
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
from collections.abc import Sequence
from pathlib import Path

from vpp.evaluation.fruits import FRUIT_KEYS

__all__ = ["PAPER_COMPARISON", "PAPER_GENERALISATION", "results_page"]

#: The paper's P3D comparison (30 episodes of 400 steps, epsilon 0.15): ROI, occupied coverage.
PAPER_COMPARISON = {"learned": (0.73, 0.85), "perimeter": (0.40, 0.55), "random": (0.22, 0.35)}
#: The paper's Table I: ROI coverage at 400 steps of the policy trained on 4 plants.
PAPER_GENERALISATION = {2: 0.745, 4: 0.726, 6: 0.722, 8: 0.675}


MASKED_NOTE = (
    "*masked*: the same network choosing only among the actions that change the pose (`action_mask=true`; "
    "see [action masks](concepts/learning.md#action-masks)). The paper's agent did not mask."
)


def _masked_note(policies: dict) -> list[str]:
    """The lines saying what a ", masked" row is, where a table has one."""
    return ["", MASKED_NOTE] if any(label.endswith(", masked") for label in policies) else []


def _read(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"results page: {path} does not exist (is this a vpp-eval run directory?)") from None
    except json.JSONDecodeError as error:
        raise ValueError(f"results page: {path} is not valid JSON ({error})") from None


def _paper(label: str) -> str:
    # the paper evaluated its learned policy with epsilon 0.15: only that row compares
    if label.startswith("learned") and label != "learned (eps 0.15)":
        return "-"
    key = "learned" if label.startswith("learned") else label
    if key not in PAPER_COMPARISON:
        return "-"
    roi, occupied = PAPER_COMPARISON[key]
    return f"{roi:.2f} / {occupied:.2f}"


def _comparison(summary: dict) -> list[str]:
    meta = summary["meta"]
    lines = [
        f"`{meta.get('command', 'vpp-eval')}`",
        "",
        f"{meta['episodes']} episodes of {meta['steps']} steps, seed {meta['seed']}; coverage of observable "
        "cells at the last step, mean ± 95 % CI; ROI AUC is the area under the ROI coverage curve (1 = all "
        "found at once).",
        "",
        "| policy | ROI coverage | occupied coverage | ROI AUC | collisions | path (m) | decision (ms) "
        "| paper (ROI / occupied) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, s in summary["policies"].items():
        lines.append(
            f"| {label} | {s['roi_coverage']:.3f} ± {s['roi_coverage_ci']:.3f} | "
            f"{s['occupied_coverage']:.3f} ± {s['occupied_coverage_ci']:.3f} | {s['roi_auc']:.3f} | "
            f"{s['collisions']:.1f} | {s['path_length_m']:.1f} | {s['decision_ms']:.1f} | {_paper(label)} |"
        )
    return lines + _masked_note(summary["policies"])


def _generalisation(study: dict) -> list[str]:
    meta, table = study["meta"], study["generalisation"]
    counts = [int(n) for n in meta["plants"]]
    lines = [
        f"`{meta.get('command', 'vpp-eval')}`",
        "",
        f"ROI coverage of observable cells after {meta['steps']} steps, mean ± 95 % CI over "
        f"{meta['episodes']} episodes per plant count (seed {meta['seed']}).",
        "",
        "| policy | " + " | ".join(f"{n} plants" for n in counts) + " |",
        "|---|" + "---|" * len(counts),
    ]
    for label, per_count in table.items():
        cells = [per_count[str(n)] for n in counts]
        lines.append(
            f"| {label} | " + " | ".join(f"{c['roi_coverage']:.3f} ± {c['roi_coverage_ci']:.3f}" for c in cells) + " |"
        )
    paper = [f"{PAPER_GENERALISATION[n]:.3f}" if n in PAPER_GENERALISATION else "-" for n in counts]
    lines.append("| paper (learned, eps 0.15) | " + " | ".join(paper) + " |")
    return lines


def _command(run_dir: Path, program: str) -> str:
    """The command line of a Hydra run, from its ``.hydra/overrides.yaml``."""
    overrides = run_dir / ".hydra" / "overrides.yaml"
    if not overrides.is_file():
        return program
    items = [line[2:].strip() for line in overrides.read_text().splitlines() if line.startswith("- ")]
    return " ".join([program, *(shlex.quote(item) for item in items)])


def _budget(run_dir: Path) -> int | None:
    """``train.total_frames`` of a Hydra training run, from its saved config."""
    config = run_dir / ".hydra" / "config.yaml"
    if not config.is_file():
        return None
    in_train = False
    for line in config.read_text().splitlines():  # plain reading: no Hydra below the entry points
        if line and not line.startswith(" "):
            in_train = line.startswith("train:")
        elif in_train and line.strip().startswith("total_frames:"):
            return int(line.split(":", 1)[1])
    return None


def _training(run_dir: Path) -> list[str]:
    """Frames, episodes, wall time and rate of a training run: from its ``summary.json``
    when it finished, else from its last checkpoint (the rate: its frames over its training
    wall time; the logged frames per second where the checkpoint has no wall time)."""
    finished = (run_dir / "summary.json").is_file()
    if finished:
        facts = _read(run_dir / "summary.json")
    else:
        from vpp.agents.checkpoint import checkpoint_info

        checkpoint = run_dir / "checkpoints" / "last.pt"
        if not checkpoint.is_file():
            raise ValueError(f"results page: {run_dir} has neither summary.json nor {checkpoint}")
        facts = checkpoint_info(checkpoint)
        fps_log = run_dir / "train" / "scalars" / "fps.csv"
        if facts.get("frames") and facts.get("wall_s"):  # the whole run's rate, over resumed parts too
            facts["fps"] = facts["frames"] / facts["wall_s"]
        elif fps_log.is_file() and fps_log.read_text().strip():
            facts["fps"] = float(fps_log.read_text().strip().splitlines()[-1].split(",")[-1])
    budget = _budget(run_dir)
    frames = facts.get("frames")
    if not finished and budget:
        frames = f"{frames} (stopped there: the run's budget was {budget}; evaluated from its last checkpoint)"
    rows = {
        "frames (environment steps)": frames,
        "episodes": facts.get("episodes"),
        "wall time (h)": round(facts["wall_s"] / 3600, 2) if facts.get("wall_s") else None,
        "frames per second (collection and learning)": round(facts["fps"], 1) if facts.get("fps") else None,
    }
    return [f"`{_command(run_dir, 'vpp-train')}`", "", *[f"- {k}: {v}" for k, v in rows.items() if v is not None]]


def _merged(runs: list[tuple[Path, dict]]) -> dict:
    """One summary from several ``vpp-eval`` runs of the same episodes (say, a new
    checkpoint beside baselines run before): their policies in order, their commands
    joined; a later run's policy replaces an earlier one's of the same label (a new
    checkpoint over the old). Runs whose episodes, steps or seed differ are refused,
    naming both."""
    (first_dir, first), *rest = runs
    same = ("episodes", "steps", "seed")
    policies, commands = dict(first["policies"]), [first["meta"].get("command", "vpp-eval")]
    for run_dir, summary in rest:
        if any(summary["meta"].get(k) != first["meta"].get(k) for k in same):
            mine = {k: summary["meta"].get(k) for k in same}
            theirs = {k: first["meta"].get(k) for k in same}
            raise ValueError(f"results page: {run_dir} ran other episodes ({mine}) than {first_dir} ({theirs})")
        policies.update(summary["policies"])
        commands.append(summary["meta"].get("command", "vpp-eval"))
    return {"meta": {**first["meta"], "command": "`, `".join(commands)}, "policies": policies}


def _arm(summary: dict) -> list[str]:
    meta = summary["meta"]
    lines = [
        f"`{meta.get('command', 'vpp-eval env=arm')}`",
        "",
        f"{meta['episodes']} trials; fruit metrics at the end of each trial (its time budget or "
        f"{meta['steps']} steps), mean ± 95 % CI. The paper reports these as curves only (its Fig. 7b-d): "
        "the learned policy finds more fruit volume sooner than the sampling planner.",
        "",
        "| policy | covered fruit volume | fruits found (0.20 m) | true ROI cells | simulated time (s) | collisions |",
        "|---|---|---|---|---|---|",
    ]
    for label, s in summary["policies"].items():
        cells = [
            f"{s[k]:.3f} ± {s[k + '_ci']:.3f}" if k != "fruit_true_roi_keys" else f"{s[k]:.0f} ± {s[k + '_ci']:.0f}"
            for k in FRUIT_KEYS
        ]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {s['sim_time']:.0f} | {s['collisions']:.0f} |")
    return lines + _masked_note(summary["policies"])


def _copy_plot(source: Path, out: Path, name: str) -> str | None:
    """Copy a run's plot to ``images/results/<name>`` beside the page; its link, or None."""
    if not source.is_file():
        return None
    images = out.parent / "images" / "results"
    images.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(source, images / name)
    return f"images/results/{name}"


def results_page(
    comparison: str | Path,
    study: str | Path | None = None,
    training: str | Path | None = None,
    out: str | Path = "docs/results.md",
    arm: str | Path | Sequence[str | Path] | None = None,
) -> Path:
    """Write the Results page from a comparison run (and a generalisation study, the
    training run of the learned policy, and an arm-env run); copies their plots beside it.

    ``arm`` may be several runs of the same trials (a new checkpoint's run beside the
    baselines' earlier one): their tables are joined; the fruit plot is the first run's,
    and the page names that run and its policies under it.

    Raises:
        ValueError: naming the file, when a run directory lacks its results.
    """
    comparison, out = Path(comparison), Path(out)
    summary = _read(comparison / "summary.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Results",
        "",
        "Generated by `python -m vpp.evaluation.report` from the run directories named below: every number "
        "comes from a run, with the command that made it. The paper's figures are from its Table I and "
        "Fig. 6 (REFERENCE.md).",
        "",
    ]
    if training is not None:
        lines += ["## The learned policy's training run", "", *_training(Path(training)), ""]
    lines += ["## Policies on the same episodes (the paper's Fig. 6)", "", *_comparison(summary), ""]
    link = _copy_plot(comparison / "coverage.png", out, "coverage.png")
    if link:
        lines += [f"![Coverage against step for every policy, with 95 % bands]({link})", ""]
    if study is not None:
        lines += ["## Generalisation to other plant counts (the paper's Table I)", ""]
        lines += [*_generalisation(_read(Path(study) / "generalisation.json")), ""]
    if arm is not None:
        arms = [Path(arm)] if isinstance(arm, str | Path) else [Path(a) for a in arm]
        runs = [(a, _read(a / "summary.json")) for a in arms]
        lines += ["## The robot-arm experiment (the paper's Fig. 7b-d)", "", *_arm(_merged(runs)), ""]
        link = _copy_plot(arms[0] / "fruits.png", out, "fruits.png")
        if link:
            first = runs[0][1]
            shown = ", ".join(first["policies"])
            caption = "Fruit metrics against simulated time, mean over trials with 95 % bands"
            lines += [f"![{caption}]({link})", ""]
            if len(arms) > 1:  # the plot is one run's: say which
                lines += [f"The plot shows the first run only ({shown}: `{first['meta'].get('command')}`).", ""]
    out.write_text("\n".join(lines))
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Write the docs' Results page from vpp-eval run directories.")
    parser.add_argument("comparison", help="a vpp-eval run directory (summary.json, coverage.png)")
    parser.add_argument("--study", help="a vpp-eval plants=[...] run directory (generalisation.json)")
    parser.add_argument("--training", help="the vpp-train run directory of the learned policy (summary.json)")
    parser.add_argument(
        "--arm", nargs="+", help="vpp-eval env=arm run directories of the same trials (summary.json, fruits.png)"
    )
    parser.add_argument("--out", default="docs/results.md")
    args = parser.parse_args(argv)
    print(results_page(args.comparison, args.study, args.training, args.out, args.arm))


if __name__ == "__main__":
    main()
