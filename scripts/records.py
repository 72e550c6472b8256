"""Compact result records: one small JSON file per finished run, to commit in place of event files.

    python scripts/records.py sweeps/main/runs --out results          # every finished run under the folders
    python scripts/records.py RUN_DIR ... --out results --overwrite    # make them again

A run directory (named `{env}__{agent}__{seed}__{time}` by the agent scripts; the agent is its
--exp-name) is finished when its last `charts/SPS` step is the run's last iteration. Its record,
`OUT/{env}/{agent}/seed{seed}.json`, holds (in both names {env} is file-safe, wrappers.file_safe_id: an id's
'/' as '+', e.g. dm_control+pendulum-swingup-v0; the record's env and flags.env are the id itself):
- identity: agent, env, seed, and the run's flags (the TEXT tab's hyper-parameters);
- curves: `charts/episodic_return` averaged over the episodes that end in each --bin steps (10,000 by
  default; null for a bin with none), and, where the run logs them, `charts/nu`,
  `charts/buffer_return_max`, `losses/entropy` (the policy's, a value per update) and `charts/success_rate` (the
  sparse tasks': 1 or 0 an episode, so a bin's mean is its success rate) averaged per bin in the same way;
- final_return: the mean return of the episodes that end in the run's last 10% of steps (final_return, below),
  with the count of those episodes, and final_success_rate, where the run logs a success rate: the same episodes'
  success rate;
- eval_return and eval_episodes, where the run logs `eval/episodic_return` (the agent scripts' deterministic
  evaluation after training): the mean return of those episodes and their count (a run without, e.g. one
  made before the scripts evaluated, has neither key);
- steps, wall_time_s (first to last event: for a resumed run, the time it was stopped included) and
  sps (the run's last `charts/SPS`; for a resumed run, since its resume);
- provenance: the run's first provenance entry (commit, dirty tree, library versions, CPU), and the
  directory it was made from;
- resumes: each time the run was stopped and went on from its checkpoint, the step it went on from and the
  commit (and dirty flag) it went on at, from the provenance entry every start writes (empty for a run
  that ran through). Its episodes after a resume are not those an uninterrupted run would have had (the
  environments start afresh), so a results table says which runs these are.
An existing record is kept (a campaign goes on where its committed records end) unless --overwrite.
A run directory two processes wrote at once (overlapping event files), or with an evaluation logged twice, gets no
record: it is refused with an error naming it, and the command exits 1 (check_one_writer).

The first stage of the results pipeline (drawn in scripts/report.py), and the home of what its later stages share:
RUN_NAME (a run directory's name), record_path and record_paths (a store's layout), and the final-return rule
(FINAL_SHARE, final_return, final_start), which scripts/plot.py, scripts/report.py, scripts/same_learning.py and
scripts/same_numbers.py import from here (scripts/parity.py reads runs through plot.py).
"""

import argparse
import ast
import json
import re
import sys
from pathlib import Path

import numpy as np
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from tensorboard.backend.event_processing.event_file_loader import EventFileLoader

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from wrappers import env_id_of, file_safe_id  # noqa: E402

RUN_NAME = re.compile(r"^(?P<env>.+?)__(?P<agent>.+)__(?P<seed>\d+)__\d+(?:_\d+)?$")
FINAL_SHARE = 0.1  # a run's final return: the mean return of the episodes that end in its last 10% of steps
CURVES = {"episodic_return": "charts/episodic_return", "nu": "charts/nu", "buffer_return_max": "charts/buffer_return_max",
          "entropy": "losses/entropy", "success_rate": "charts/success_rate"}


def table_rows(text: str) -> dict[str, str]:
    """The |key|value| rows of a markdown table written to the TEXT tab."""
    return {line.split("|")[1]: line.split("|")[2] for line in text.splitlines()[2:] if line.count("|") >= 3}


def value(text: str):
    """A flag's value as its Python literal where it is one (3, 0.5, True, None), else the string."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def binned(steps: np.ndarray, values: np.ndarray, bin_size: int, last_step: int) -> list:
    """The mean of the values logged in each bin of bin_size steps (bin i holds steps (i*b, (i+1)*b]), None if none."""
    bins = (np.maximum(steps, 1) - 1) // bin_size
    return [float(values[bins == i].mean()) if np.any(bins == i) else None for i in range(-(-last_step // bin_size))]


def final_episodes(steps: np.ndarray) -> np.ndarray:
    """Which of a run's episodes (by the steps they end at) its final return averages: those that end in its last
    FINAL_SHARE of steps, the steps from (1 - FINAL_SHARE) of its last episode's end on."""
    return steps >= (1 - FINAL_SHARE) * steps.max()


def final_return(steps: np.ndarray, returns: np.ndarray) -> float:
    """The mean return of the episodes that end in the run's last 10% of steps (FINAL_SHARE)."""
    return float(returns[final_episodes(steps)].mean())


def final_steps(end: int) -> int:
    """How many of a run's first `end` steps are its last 10% (FINAL_SHARE), rounded down."""
    return int(end * FINAL_SHARE)


def final_start(end: int) -> int:
    """The step after which the last 10% of a run's first `end` steps lie: where a final return read from a
    record's bins starts."""
    return end - final_steps(end)


class TwoWriters(ValueError):
    """A run directory written by two processes at once, or evaluated twice: not one run's numbers."""


def check_one_writer(run_dir: Path) -> None:
    """Raise TwoWriters unless the run directory is one uninterrupted lineage: each process that wrote it (a start,
    then each resume) writes an event file of its own, so the files' spans of wall time must follow one another
    without overlap, and the evaluation after training must be one writer's.
    The agent scripts lock a run directory to one writer (hold_run_dirs); this catches a directory that two
    writers shared all the same (made before the lock, or by hand)."""
    spans, evaluations = [], {}
    for path in sorted(run_dir.glob("events.out.tfevents.*")):
        walls, evaluated = [], 0
        for event in EventFileLoader(str(path)).Load():
            walls.append(event.wall_time)
            evaluated += sum(value.tag == "eval/episodic_return" for value in event.summary.value)
        if walls:
            spans.append((min(walls), max(walls), path.name))
        if evaluated:
            evaluations[path.name] = evaluated
    spans.sort()
    for (_, end, earlier), (start, _, later) in zip(spans, spans[1:]):
        if start < end:
            raise TwoWriters(f"{run_dir}: two writers at once ({earlier} and {later} overlap in time)")
    if len(evaluations) > 1:  # (its count may differ from the flags': --eval-episodes may change on --resume)
        raise TwoWriters(f"{run_dir}: its evaluation comes from {len(evaluations)} writers ({', '.join(evaluations)}), "
                         "where one run has one")


def record(run_dir: Path, bin_size: int) -> dict | None:
    """The record of a finished run directory, or None if it is not a finished run; TwoWriters if two processes
    wrote it (check_one_writer)."""
    match = RUN_NAME.match(run_dir.name)
    if not match:
        return None
    events = EventAccumulator(str(run_dir), size_guidance={"scalars": 0, "tensors": 0})
    events.Reload()
    scalars, texts = events.Tags()["scalars"], events.Tags()["tensors"]
    if "charts/SPS" not in scalars or "hyperparameters/text_summary" not in texts:
        return None
    text = {tag: [(e.step, e.tensor_proto.string_val[0].decode()) for e in events.Tensors(tag)] for tag in texts}
    flags = {key: value(v) for key, v in table_rows(text["hyperparameters/text_summary"][0][1]).items()}
    batch = flags["num_envs"] * flags["num_steps"]
    last_step = flags["total_timesteps"] // batch * batch
    sps = events.Scalars("charts/SPS")
    if sps[-1].step != last_step:
        return None  # unfinished
    check_one_writer(run_dir)
    curves, final, episodes, success = {}, None, 0, {}
    for name, tag in CURVES.items():
        if tag in scalars:
            logged = events.Scalars(tag)
            steps, values = np.array([e.step for e in logged]), np.array([e.value for e in logged])
            curves[name] = binned(steps, values, bin_size, last_step)
            if name == "episodic_return":
                final, episodes = final_return(steps, values), int(final_episodes(steps).sum())
            if name == "success_rate":
                success = {"final_success_rate": final_return(steps, values)}
    evaluation = {}
    if "eval/episodic_return" in scalars:
        returns = [e.value for e in events.Scalars("eval/episodic_return")]
        evaluation = {"eval_return": float(np.mean(returns)), "eval_episodes": len(returns)}
    starts = [(step, table_rows(written)) for step, written in text.get("provenance/text_summary", [])]
    provenance = starts[0][1] if starts else {}
    walls = [e.wall_time for tag in scalars for e in events.Scalars(tag)]
    return {"agent": match["agent"], "env": env_id_of(match["env"]), "seed": int(match["seed"]), "flags": flags,
            "bin_steps": bin_size, "curves": curves, "final_return": final, "final_episodes": episodes, **success,
            **evaluation,
            "steps": last_step, "wall_time_s": round(max(walls) - min(walls), 1), "sps": int(sps[-1].value),
            "provenance": {key: value(v) if key == "dirty" else v for key, v in provenance.items()},
            "resumes": [{"step": step, "commit": rows.get("commit"), "dirty": value(rows.get("dirty", "None"))}
                        for step, rows in starts[1:]],
            "run_dir": run_dir.name}


def record_path(out: Path, env: str, agent: str, seed: int) -> Path:
    """Where a run's record goes in a store: OUT/{env}/{agent}/seed{seed}.json, {env} file-safe (file_safe_id)."""
    return out / file_safe_id(env) / agent / f"seed{seed}.json"


def record_paths(store: Path) -> list[Path]:
    """The records of a store, in path order: those in its own layout (record_path), not those a folder deeper,
    which belong to another study (results/parity/) or grid (results/3m/)."""
    return sorted(store.glob("*/*/seed*.json"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", type=Path, help="run directories, or folders holding them")
    parser.add_argument("--out", type=Path, required=True, help="the records' folder (e.g. results/)")
    parser.add_argument("--bin", type=int, default=10_000, help="steps per curve bin")
    parser.add_argument("--overwrite", action="store_true", help="make existing records again")
    args = parser.parse_args()
    if missing := [str(f) for f in args.folders if not f.is_dir()]:
        parser.error(f"no such folder: {' '.join(missing)}")
    if args.bin < 1:
        parser.error(f"--bin must be a positive number of steps, got {args.bin}")
    run_dirs = sorted({path.parent for folder in args.folders for path in folder.rglob("events.out.tfevents.*")})
    made = kept = skipped = refused = 0
    for run_dir in run_dirs:
        match = RUN_NAME.match(run_dir.name)
        if match and record_path(args.out, match["env"], match["agent"], int(match["seed"])).exists() and not args.overwrite:
            kept += 1
            continue
        try:
            result = record(run_dir, args.bin)
        except TwoWriters as error:
            refused += 1
            print(f"error: {error}: no record made", file=sys.stderr)
            continue
        if result is None:
            skipped += 1
            print(f"not finished (no record): {run_dir}")
            continue
        path = record_path(args.out, result["env"], result["agent"], result["seed"])
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result, indent=1) + "\n")
        made += 1
    print(f"records: {made} made, {kept} kept, {skipped} runs not finished, {refused} refused, in {args.out}")
    sys.exit(1 if refused else 0)


if __name__ == "__main__":
    main()
