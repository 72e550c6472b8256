"""scripts/sweep.sh on a real SLURM: a single-node cluster (slurmctld, slurmd and munged from Debian's slurm-wlm and
munge) started on a temporary config for these tests and stopped after them, by PID. The job files go through
sbatch; tasks run the agents for real; a task is requeued by `scontrol requeue`, and one requeues itself when its
time limit nears."""

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from conftest import REPO

SWEEP = str(REPO / "scripts" / "sweep.sh")
SEARCH = os.pathsep.join([os.environ.get("PATH", ""), "/usr/sbin", "/sbin"])  # where Debian puts the daemons
MISSING = [name for name in ("munged", "slurmctld", "slurmd", "sbatch", "scontrol", "scancel", "squeue", "sinfo")
           if not shutil.which(name, path=SEARCH)]
pytestmark = [
    pytest.mark.skipif(bool(MISSING), reason=f"SLURM is not installed (no {', '.join(MISSING)}): "
                                             "apt-get install slurm-wlm munge"),
    pytest.mark.skipif(os.geteuid() != 0, reason="slurmd must run as root to start jobs"),
]
# 512-step iterations, a checkpoint after each: short runs that stop and resume at many points.
SHORT = ["--num-steps", "512", "--num-minibatches", "4", "--update-epochs", "2", "--save-every", "1"]


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def slurm_conf(folder: Path) -> str:
    """One node with this machine's CPUs, plugins that need no cgroups, and short timers: a requeued job waits
    cred_expire (default 120 s) before it may start again, and the main scheduler passes every sched_interval
    (default 60 s), so the defaults would make each requeue cost about 3 minutes."""
    host = socket.gethostname().split(".")[0]
    return f"""ClusterName=eerltest
SlurmctldHost={host}(127.0.0.1)
SlurmUser=root
SlurmctldPort={free_port()}
SlurmdPort={free_port()}
AuthType=auth/munge
AuthInfo=socket={folder}/munge.socket,cred_expire=10
CredType=cred/munge
StateSaveLocation={folder}/state
SlurmdSpoolDir={folder}/spool
SlurmctldPidFile={folder}/slurmctld.pid
SlurmdPidFile={folder}/slurmd.pid
SlurmctldLogFile={folder}/slurmctld.log
SlurmdLogFile={folder}/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerParameters=sched_interval=2
JobRequeue=1
KillWait=10
ReturnToService=2
MpiDefault=none
MailProg=/bin/true
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
NodeName=eerl NodeAddr=127.0.0.1 CPUs={os.cpu_count()} State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
PartitionName=short Nodes=ALL MaxTime=2 State=UP
"""


def text(path: Path) -> str:
    """A log's text so far (none before its task starts)."""
    return path.read_text() if path.exists() else ""


def wait_for(condition, timeout: float, what: str, logs: list[Path] = ()):
    """Poll until condition() is truthy; fail after timeout seconds, saying what was awaited and showing the logs."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.5)
    shown = "\n".join(f"--- {log}\n{text(log)}" for log in logs)
    raise AssertionError(f"no {what} after {timeout} s\n{shown}")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """The environment for SLURM's clients (SLURM_CONF) while munged, slurmctld and slurmd run in the foreground
    as this fixture's children; after the tests it cancels what is left and stops each of them by its PID."""
    folder = tmp_path_factory.mktemp("slurm")
    (folder / "state").mkdir()
    (folder / "spool").mkdir()
    key = folder / "munge.key"
    key.write_bytes(os.urandom(1024))
    key.chmod(0o600)
    conf = folder / "slurm.conf"
    conf.write_text(slurm_conf(folder))
    # Only this cluster's settings: were the suite itself run in a SLURM job, its variables would mislead sbatch.
    env = {**{k: v for k, v in os.environ.items() if not k.startswith(("SLURM_", "SBATCH_"))}, "SLURM_CONF": str(conf)}
    daemons = []
    try:
        for command in (["munged", "--foreground", "--force", f"--socket={folder}/munge.socket", f"--key-file={key}",
                         f"--pid-file={folder}/munged.pid", f"--log-file={folder}/munged.log",
                         f"--seed-file={folder}/munged.seed"],
                        ["slurmctld", "-D", "-f", str(conf)],
                        ["slurmd", "-D", "-N", "eerl", "-f", str(conf)]):
            with open(folder / f"{command[0]}.out", "w") as log:  # what it says before its log file is open
                daemons.append(subprocess.Popen([shutil.which(command[0], path=SEARCH), *command[1:]], env=env,
                                                stdout=log, stderr=subprocess.STDOUT))
            if command[0] == "munged":
                wait_for(lambda: (folder / "munge.socket").exists(), 30, "munge socket", [folder / "munged.log"])
        wait_for(lambda: "idle" in subprocess.run(["sinfo", "-h", "-o", "%T"], env=env, capture_output=True,
                                                  text=True).stdout, 60, "idle node",
                 [folder / "slurmctld.log", folder / "slurmd.log"])
        yield env
    finally:
        if daemons:
            subprocess.run(["scancel", "--full", "--user", "root"], env=env, capture_output=True)
            try:  # a cancelled task checkpoints within KillWait; then its node is free
                wait_for(lambda: not subprocess.run(["squeue", "-h"], env=env, capture_output=True, text=True).stdout,
                         60, "empty queue")
            except AssertionError:
                pass  # stop the daemons all the same
        for daemon in reversed(daemons):
            daemon.send_signal(signal.SIGTERM)
            try:
                daemon.wait(timeout=30)
            except subprocess.TimeoutExpired:
                daemon.kill()
                daemon.wait()


def submission(cluster, out: Path, steps: int, *args: str, envs: str = "Hopper-v5", run_flags=()) -> tuple[str, str]:
    """A ppo sweep of `steps` steps a run (and run_flags), through sweep.sh --slurm --submit with the test's python (the
    sweep makes it absolute): the array's job id, and what the sweep printed."""
    made = subprocess.run(["bash", SWEEP, "--agents", "ppo", "--envs", envs, "--out", str(out), *args, "--slurm",
                           "--submit", "--", *SHORT, "--total-timesteps", str(steps), *run_flags], capture_output=True,
                          text=True, timeout=120, env={**cluster, "PYTHON": sys.executable})
    assert made.returncode == 0, made.stdout + made.stderr
    return re.search(r"Submitted batch job (\d+)", made.stdout).group(1), made.stdout


def submit(cluster, out: Path, steps: int, *args: str) -> str:
    """The array's job id of a submission (above) on Hopper-v5."""
    return submission(cluster, out, steps, *args)[0]


def job_state(cluster, job: str) -> dict[str, str]:
    shown = subprocess.run(["scontrol", "show", "job", job], env=cluster, capture_output=True, text=True).stdout
    return dict(re.findall(r"(JobState|Reason|Restarts|ExitCode)=(\S+)", shown))


def head() -> str:
    return subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()


def test_a_sweep_submitted_through_sbatch_runs_its_tasks_to_done_markers_and_records(cluster, tmp_path):
    out, results = tmp_path / "sweep", tmp_path / "results"
    # --export=NONE: the task gets none of this environment, its python is the job file's absolute path.
    job = submit(cluster, out, 2048, "--seeds", "1 2", "--results", str(results), "--slurm-opts", "--export=NONE")
    for task in ("1", "2"):
        wait_for(lambda: job_state(cluster, f"{job}_{task}").get("JobState") == "COMPLETED", 150,
                 f"completed task {task}", [out / "logs" / f"slurm-{job}_{task}.out"])
        assert job_state(cluster, f"{job}_{task}")["ExitCode"] == "0:0"
    for seed in (1, 2):
        assert (out / "logs" / f"ppo__Hopper-v5__{seed}.done").exists()
        record = json.loads((results / "Hopper-v5" / "ppo" / f"seed{seed}.json").read_text())
        assert record["steps"] == 2048 and record["resumes"] == []
        assert record["provenance"]["commit"] == head()  # the code submitted, run from its copy
    # Submitted again when all is done: nothing to run, no job file, no sbatch call (it would fail on an array 1-0).
    again = subprocess.run(["bash", SWEEP, "--agents", "ppo", "--envs", "Hopper-v5", "--seeds", "1 2", "--out",
                            str(out), "--slurm", "--submit"], capture_output=True, text=True, env=cluster, timeout=60)
    assert again.returncode == 0 and again.stdout.splitlines()[-1].startswith("sweep: nothing to run:"), again.stdout
    assert len(list(out.glob("sweep.*.sbatch"))) == 1


def test_a_task_requeued_by_scontrol_resumes_from_its_checkpoint_and_ends_done(cluster, tmp_path):
    out, results = tmp_path / "sweep", tmp_path / "results"
    job = submit(cluster, out, 20480, "--seeds", "5", "--results", str(results))
    slurm_log = out / "logs" / f"slurm-{job}_1.out"
    wait_for(lambda: list((out / "runs").glob("*/*/checkpoint.pt")), 120, "first checkpoint", [slurm_log])
    subprocess.run(["scontrol", "requeue", f"{job}_1"], env=cluster, check=True)
    wait_for(lambda: job_state(cluster, f"{job}_1").get("JobState") == "COMPLETED", 150, "completed task",
             [slurm_log, out / "logs" / "ppo__Hopper-v5__5.log"])
    assert job_state(cluster, f"{job}_1")["Restarts"] == "1"
    log = slurm_log.read_text()  # both attempts: the log is appended to, not overwritten
    assert f"task 1 ({job}_1, restart 0)" in log and f"task 1 ({job}_1, restart 1)" in log, log
    assert "stop  ppo__Hopper-v5__5" in log and "resume ppo__Hopper-v5__5" in log and "done  ppo__Hopper-v5__5" in log
    record = json.loads((results / "Hopper-v5" / "ppo" / "seed5.json").read_text())
    assert record["steps"] == 20480 and len(record["resumes"]) == 1 and 0 < record["resumes"][0]["step"] < 20480
    assert record["resumes"][0]["commit"] == record["provenance"]["commit"] == head()


def test_a_task_near_its_time_limit_checkpoints_and_requeues_itself(cluster, tmp_path):
    out = tmp_path / "sweep"
    # A 1-minute limit: SIGUSR1 10 s before it (SLURM may send it up to 30 s earlier); far more steps than fit.
    job = submit(cluster, out, 10_000_000, "--seeds", "7", "--slurm-opts", "--time=1")
    assert "#SBATCH --signal=B:USR1@10" in next(out.glob("sweep.*.sbatch")).read_text()
    slurm_log, run_log = out / "logs" / f"slurm-{job}_1.out", out / "logs" / "ppo__Hopper-v5__7.log"
    # Back in the queue (not FAILED, not TIMEOUT), then running again from its checkpoint. (Should the signal come
    # before the run has made its first checkpoint, the next cycle starts it again and the one after resumes it.)
    wait_for(lambda: "resuming" in text(run_log), 240, "resumed run", [slurm_log, run_log])
    before, resumed = run_log.read_text().split("resuming")
    stopped_at = int(re.findall(r"stopped by SIGTERM at step (\d+)", before)[-1])
    assert f"at step {stopped_at}\n" in resumed.splitlines(keepends=True)[0]
    assert re.search(rf"requeue {job}_1 at .*: its time limit is near", slurm_log.read_text())
    assert int(job_state(cluster, f"{job}_1")["Restarts"]) >= 1 and "TIME LIMIT" not in slurm_log.read_text()
    # scancel stops it for good: its checkpoint is kept, the task is not requeued.
    subprocess.run(["scancel", f"{job}_1"], env=cluster, check=True)
    wait_for(lambda: job_state(cluster, f"{job}_1").get("JobState") == "CANCELLED", 60, "cancelled task", [slurm_log])
    (checkpoint,) = (out / "runs").glob("*/*/checkpoint.pt")
    assert torch.load(checkpoint, weights_only=True)["global_step"] >= stopped_at
    assert (out / "logs" / "ppo__Hopper-v5__7.stopped").exists()


def test_a_second_submission_over_queued_and_running_tasks_leaves_them_to_them(cluster, tmp_path):
    out, results = tmp_path / "sweep", tmp_path / "results"
    evaluation = ["--eval-episodes", "2"]
    first, _ = submission(cluster, out, 2048, "--seeds", "1 2", "--results", str(results), run_flags=evaluation)
    second, printed = submission(cluster, out, 2048, "--seeds", "1 2 3", "--results", str(results), run_flags=evaluation)
    for seed in (1, 2):  # running, or still pending: the first array's either way
        assert re.search(rf"held  ppo__Hopper-v5__{seed} \(by array task {first}_{seed}, (pending|running)\): left to it",
                         printed), printed
    assert "2 seeds left to another sweep or array that holds them: ppo__Hopper-v5__1 ppo__Hopper-v5__2" in printed
    assert "#SBATCH --array=1-1" in Path(re.search(r"^wrote (\S+\.sbatch):", printed, re.M).group(1)).read_text()
    for job, tasks in ((first, 2), (second, 1)):
        summary = out / "logs" / f"summary-{job}.txt"  # the summary job's, after the array's last task
        wait_for(lambda: "sweep: " in text(summary), 240, f"summary of {job}", [out / "logs" / f"slurm-{job}_1.out"])
        assert text(summary).splitlines()[-1] == f"sweep: {tasks} runs, {tasks} done, 0 failed", text(summary)
    for seed in (1, 2, 3):  # each trained once: one run directory, one record of one writer
        assert len(list((out / "runs").glob(f"*/Hopper-v5__ppo__{seed}__*"))) == 1
        record = json.loads((results / "Hopper-v5" / "ppo" / f"seed{seed}.json").read_text())
        assert record["eval_episodes"] == 2 and record["resumes"] == []
    assert "held" not in text(out / "logs" / f"slurm-{second}_1.out")


def test_without_time_a_task_has_its_partitions_limit_and_the_summary_names_each_failure(cluster, tmp_path):
    out = tmp_path / "sweep"
    # A 2-minute partition: a limit forced above it would leave the array pending (Reason=PartitionTimeLimit).
    job, _ = submission(cluster, out, 2048, "--seeds", "1", "--slurm-opts", "--partition short",
                        envs="Hopper-v5 Nope-v9")
    job_file = next(out.glob("sweep.*.sbatch")).read_text().splitlines()
    assert "#SBATCH --partition short" in job_file and "#SBATCH --signal=B:USR1@12" in job_file
    assert not [line for line in job_file if line.startswith(("#SBATCH --time", "#SBATCH -t"))]
    summary = out / "logs" / f"summary-{job}.txt"
    wait_for(lambda: "sweep: " in text(summary), 240, "summary", [out / "logs" / f"slurm-{job}_1.out"])
    assert job_state(cluster, f"{job}_1")["JobState"] == "COMPLETED"
    assert job_state(cluster, f"{job}_2")["JobState"] == "FAILED"
    lines = text(summary).splitlines()
    assert lines[-1] == "sweep: 2 runs, 1 done, 1 failed", lines
    assert lines[0].startswith("failed: ppo__Nope-v9__1: error: unknown --env 'Nope-v9'")
    assert lines[0].endswith(f"(see {out}/logs/ppo__Nope-v9__1.log)")
