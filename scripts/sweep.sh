#!/usr/bin/env bash
# Seed sweeps: the cross product of agents x envs x seeds, run locally N at a time or as a SLURM job array.
#
#   scripts/sweep.sh --agents "ppo ee_first_exp" --envs "Hopper-v5 Walker2d-v5" --seeds "1 2 3" \
#       --workers 2 --out sweeps/main -- --total-timesteps 300000
#   scripts/sweep.sh ... --dry-run            # list the commands, run nothing
#   scripts/sweep.sh ... --slurm [--submit]   # write (and submit) one job array, a task per run
#   scripts/sweep.sh ... --slurm --slurm-opts "--partition cpu --mem=4G" --workers 20   # at most 20 at once
#   scripts/sweep.sh ... --seeds "1 2 3 4 5" --seeds-per-process 5   # one process per (agent, env)
#   scripts/sweep.sh --plan scripts/campaign.plan --seeds "1 2 3 4 5" ...  # (env, agents) lines, in order
#   scripts/sweep.sh --out sweeps/main --summary   # each run's state, the failed ones with their errors
#
# --plan FILE takes the place of --agents and --envs: each line `ENV AGENT [AGENT ...]` (blank lines and
# `#` comments aside) adds those runs, in the file's order, so that a campaign of several grids runs as
# one queue (no core waits for a grid's last run before the next grid starts).
# Everything after `--` goes to every run. With --seeds-per-process N, consecutive seeds that are not
# done yet go N at a time into one process (`--seed FIRST --num-seeds COUNT`), which trains them side
# by side; a run's KEY is then agent__env__FIRST-LAST. Each run logs its console to OUT/logs/KEY.log and
# its TensorBoard events (one run directory per seed) to OUT/runs/KEY/; a run that exits 0 leaves
# OUT/logs/agent__env__SEED.done for each of its seeds, so a restarted sweep skips those seeds, however
# they are packed. With --results DIR, each finished run also leaves its seeds' compact records
# (scripts/records.py: DIR/env/agent/seedS.json, to commit), and a seed whose record is in DIR counts
# as done: a campaign restarted on another machine goes on where its committed records end. An unfinished run's partial events are moved to OUT/incomplete/ (kept, not plotted) before it
# starts again. A failing run does not stop the others: the sweep reports it at the end and exits 1, as it does
# when stopped (its summary then counts the runs stopped, which resume, and those not started).
# The SLURM array's task i runs line i of its own frozen copy of the commands (OUT/commands.STAMP.tsv,
# beside OUT/sweep.STAMP.sbatch) through `sweep.sh --out OUT --commands FILE --task i`, the same code
# path the local back end takes, in a frozen copy of the code (OUT/code.STAMP: a clone of the commit,
# with the tree's uncommitted changes to tracked files), so a task that starts hours later runs what was
# submitted and its record names that commit. The job file names the python it was made with, as an
# absolute path checked to import torch and gymnasium (set PYTHON=/path/to/venv/bin/python to choose).
# The array asks SLURM for --requeue and for SIGUSR1 a tenth of the time limit before it (at least 10 s,
# at most 300 s; SLURM may send it up to 60 s earlier still): the run answers with a checkpoint, and the
# task requeues itself (`scontrol requeue`), to resume from it. A task exits 0 when its run is done, 1
# when it failed, 75 when it was stopped with its checkpoint kept. --workers N becomes the array's %N
# throttle; without --time in --slurm-opts, each task has its partition's own limit. After the array's last
# task a short job writes its summary (OUT/logs/summary-JOB.txt); `--summary [--commands FILE]` prints it by hand.
# One writer per run: a seed is run by the one sweep or task that holds its lock (OUT/logs/agent__env__SEED.lock);
# another sweep, local or submitted, over the same OUT leaves it, and a queued array task's seeds, to them, and
# says which. More in docs/slurm.md.
set -uo pipefail

# Agent name -> script and flags: the paper's five agents (Fig. 3), the exploration ablations (Fig. 4),
# direct mixing with beta in {1, 2, 4, 8, 16} (Fig. 5), our adaptive nu and EE's imitation stage from the
# first step (neither in the paper).
AGENT_NAMES=(ppo ppo_rnd ppo_gasil ee_interval ee_first_exp ee_no_exp ee_random_exp
             direct_b1 direct_b2 direct_b4 direct_b8 direct_b16 ee_adaptive ee_imitate_only)
declare -A AGENT=(
    [ppo]="ppo.py"
    [ppo_rnd]="ppo_rnd.py"
    [ppo_gasil]="ppo_gasil.py"
    [ee_interval]="ee_ppo.py --schedule interval"
    [ee_first_exp]="ee_ppo.py --schedule first_exp"
    [ee_no_exp]="ee_ppo.py --schedule first_exp --explore-mode none"
    [ee_random_exp]="ee_ppo.py --schedule first_exp --explore-mode random"
    [direct_b1]="ee_ppo.py --schedule direct --beta 1"
    [direct_b2]="ee_ppo.py --schedule direct --beta 2"
    [direct_b4]="ee_ppo.py --schedule direct --beta 4"
    [direct_b8]="ee_ppo.py --schedule direct --beta 8"
    [direct_b16]="ee_ppo.py --schedule direct --beta 16"
    [ee_adaptive]="ee_ppo.py --schedule adaptive"
    [ee_imitate_only]="ee_ppo.py --schedule first_exp --explore-steps 0"
)

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PYTHON="${PYTHON:-python}"
STOPPED=75  # a task's exit status when its run was stopped with its checkpoint kept (sysexits' EX_TEMPFAIL)
die() { echo "sweep.sh: error: $*" >&2; exit 2; }
file_safe() { printf '%s' "${1//\//+}"; }  # an env id in keys, logs, markers, record folders: '/' as '+' (wrappers.file_safe_id)

agents="" envs="" plan="" seeds="" workers=1 workers_given=0 per_process=1 out="" results="" task_commands="" dry_run=0 slurm=0 submit=0 slurm_opts="" task="" summary=0 array_job=""
extra=()
while (($#)); do
    case "$1" in
        --agents) agents="${2-}"; shift 2 ;;
        --envs) envs="${2-}"; shift 2 ;;
        --plan) plan="${2-}"; shift 2 ;;
        --seeds) seeds="${2-}"; shift 2 ;;
        --workers) workers="${2-}" workers_given=1; shift 2 ;;
        --seeds-per-process) per_process="${2-}"; shift 2 ;;
        --results) results="${2-}"; shift 2 ;;
        --out) out="${2-}"; shift 2 ;;
        --dry-run) dry_run=1; shift ;;
        --slurm) slurm=1; shift ;;
        --submit) submit=1; shift ;;
        --slurm-opts) slurm_opts="${2-}"; shift 2 ;;
        --task) task="${2-}"; shift 2 ;;
        --summary) summary=1; shift ;;
        --job) array_job="${2-}"; shift 2 ;;
        --commands) task_commands="${2-}"; shift 2 ;;
        --) shift; extra=("$@"); break ;;
        *) die "unknown option '$1' (see the header of scripts/sweep.sh)" ;;
    esac
done
[[ -n "$out" ]] || die "--out DIR is required"
out="$(mkdir -p "$out" && cd "$out" && pwd)"
[[ -z "$results" ]] || results="$(mkdir -p "$results" && cd "$results" && pwd)"
commands="$out/commands.tsv"

# The per-seed done markers of a run KEY (agent__env__SEED or agent__env__FIRST-LAST).
seed_markers() {
    local key="$1" prefix="${1%__*}" range="${1##*__}" seed
    for ((seed = ${range%-*}; seed <= ${range#*-}; seed++)); do echo "$out/logs/${prefix}__$seed.done"; done
}

# Whether a seed's run is done: its done marker, or its record in --results.
seed_done() {  # marker path (OUT/logs/agent__env__SEED.done)
    local name="${1##*/}" agent env seed
    name="${name%.done}" agent="${name%%__*}" seed="${name##*__}"
    env="${name#*__}" env="${env%__*}"
    [[ -e "$1" ]] || [[ -n "$results" && -e "$results/$env/$agent/seed$seed.json" ]]
}

# One writer per seed: a sweep (or array task) holds OUT/logs/agent__env__SEED.lock with flock(1) while it runs
# that seed (its run inherits the descriptor, so a run that outlives its sweep keeps it). The kernel drops it when
# its last holder ends, however it ends, so a dead sweep's lock never blocks a resume; over NFS, Linux emulates
# flock with the server's POSIX locks, so it holds across nodes. The file's text names the holder (written through
# the locked descriptor: on NFS a second descriptor's close would drop the lock).
command -v flock > /dev/null || die "flock (util-linux) is needed to give each run one writer: install it"
seed_lock() { echo "${1%.done}.lock"; }  # marker path -> lock path
holder_of() { local text; text="$(sed 's/ *$//' "$1" 2> /dev/null)"; echo "${text:-a sweep that is starting}"; }

# Whether another live sweep or array task holds a seed (its marker path); "holder" says who. A probe takes the
# lock for an instant, so a run starting at that instant waits a second for it (hold_seeds); a probe waits a second
# too, for a holder that was killed a moment ago and is still being torn down (its lock goes with its last byte).
seed_held() {
    local lock fd
    lock="$(seed_lock "$1")"
    [[ -e "$lock" ]] || return 1
    exec {fd}<> "$lock"
    if flock -w 1 "$fd"; then exec {fd}>&-; return 1; fi
    holder="$(holder_of "$lock")"; exec {fd}>&-
}

# Take the locks of every seed of a run KEY, or none: on failure, "holder" names the first seed's holder.
hold_seeds() {
    local marker lock fd fds=()
    mkdir -p "$out/logs"
    for marker in $(seed_markers "$1"); do
        lock="$(seed_lock "$marker")"
        exec {fd}<> "$lock"
        if ! flock -w 1 "$fd"; then
            holder="${marker##*/}" holder="${holder%.done} by $(holder_of "$lock")"
            exec {fd}>&-
            for fd in "${fds[@]}"; do exec {fd}>&-; done
            return 1
        fi
        fds+=("$fd")
    done
    for fd in "${fds[@]}"; do printf '%-200s\n' "$me since $(date -u '+%F %T') UTC" >&"$fd"; done
}
me="sweep.sh pid $$ on $(hostname -s)"  # who holds a lock, as the next sweep's message names it

# One run: skip it if all its seeds are done; continue it with --resume if it left a checkpoint (a
# kill, the end of a session, a SLURM time limit or preemption), else set aside its partial events and
# start it. SIGTERM or SIGUSR1 to the sweep goes on to the run, which then writes its checkpoint and
# stops; stop_signal says which came. Mark it done (each of its seeds; returns 0), stopped (returns
# $STOPPED) or failed (returns 1). A run that exits 0 is done even if a signal came as it finished.
run_one() {
    local key="$1" cmd="$2" marker pending=0 checkpoint child status
    stop_signal=""
    for marker in $(seed_markers "$key"); do seed_done "$marker" || pending=1; done
    if ((!pending)); then echo "skip  $key (done)"; return 0; fi
    if ! hold_seeds "$key"; then  # another live sweep or array task runs it: its writer, not this one
        echo "held  $key ($holder): another sweep runs it"; return 0
    fi
    pending=0  # again, under the locks: the sweep that held them may have finished it
    for marker in $(seed_markers "$key"); do seed_done "$marker" || pending=1; done
    if ((!pending)); then echo "skip  $key (done)"; return 0; fi
    mkdir -p "$out/logs" "$out/incomplete"
    checkpoint="$(find "$out/runs/$key" -name checkpoint.pt -print -quit 2>/dev/null)"
    if [[ -n "$checkpoint" ]]; then  # the script, and its run's own flags from the checkpoint
        cmd="${cmd%% *} --resume $(printf %q "$(dirname "$checkpoint")")"
        echo "resume $key"
    else
        if [[ -d "$out/runs/$key" ]]; then mv "$out/runs/$key" "$out/incomplete/$key.$(date +%s)"; fi
        echo "start $key"
    fi
    rm -f "$out/logs/$key.failed" "$out/logs/$key.stopped"
    echo "=== $(date -u '+%F %T') $cmd" >> "$out/logs/$key.log"
    trap 'stop_signal=TERM; kill -TERM "$child" 2> /dev/null' TERM
    trap 'stop_signal=USR1; kill -TERM "$child" 2> /dev/null' USR1
    (cd "$REPO" && OMP_NUM_THREADS=1 eval "exec $PYTHON $cmd") >> "$out/logs/$key.log" 2>&1 &
    child=$!
    while kill -0 "$child" 2> /dev/null; do wait "$child"; done  # a signal ends a wait, not the run
    wait "$child"; status=$?  # the run's own status (bash keeps it), not that of a wait a signal ended
    trap : TERM USR1  # the run has ended: a signal now must not cut its markers and records short
    if ((status == 0)); then
        for marker in $(seed_markers "$key"); do touch "$marker"; done; echo "done  $key"
        if [[ -n "$results" ]]; then
            (cd "$REPO" && eval "$PYTHON scripts/records.py $(printf %q "$out/runs/$key") --out $(printf %q "$results")") \
                >> "$out/logs/$key.log" 2>&1 || echo "FAIL  $key: no record made (see $out/logs/$key.log)"
        fi
    elif [[ -n "$stop_signal" ]]; then
        touch "$out/logs/$key.stopped"; echo "stop  $key (its checkpoint is kept: a restarted sweep resumes it)"
        return $STOPPED
    else
        touch "$out/logs/$key.failed"; echo "FAIL  $key (see $out/logs/$key.log)"; return 1
    fi
}

# The account of a sweep's runs, from its commands file: what each run's markers and locks say now. A local sweep
# ends with it; an array's summary job (after its last task) writes it to OUT/logs/summary-JOB.txt; `--summary`
# prints it at any time. A failed run is shown with the error its log ends with (and, for an array, the last
# line SLURM wrote of its task), within a screen. Returns 0 when nothing is left to do.
summarize() {  # commands file, array job id (or "")
    local key index=0 marker state failed=() stopped=() unstarted=() held=() finished=0 reason
    while IFS=$'\t' read -r key _; do
        index=$((index + 1)) state=done
        if [[ -e "$out/logs/$key.failed" ]]; then state=failed
        elif [[ -e "$out/logs/$key.stopped" ]]; then state=stopped
        else
            for marker in $(seed_markers "$key"); do
                seed_done "$marker" && continue
                if seed_held "$marker"; then state=held; continue; fi
                # The lock is free: its holder may have ended the run while the probe waited for it (a holder writes
                # its markers before its lock goes).
                seed_done "$marker" && continue
                if [[ -e "$out/logs/$key.failed" ]]; then state=failed
                elif [[ -e "$out/logs/$key.stopped" ]]; then state=stopped
                else state=unstarted; fi
                break
            done
        fi
        case $state in
            done) finished=$((finished + 1)) ;;
            failed) failed+=("$key")
                ((${#failed[@]} <= 20)) || continue
                reason="$(grep -E '^(error|[A-Za-z.]*(Error|Exception))\b' "$out/logs/$key.log" 2> /dev/null | tail -n 1)"
                echo "failed: $key: ${reason:-$(tail -n 1 "$out/logs/$key.log" 2> /dev/null)} (see $out/logs/$key.log)"
                reason="$([[ -z "$2" ]] || grep -h slurmstepd "$out/logs/slurm-$2_$index.out" 2> /dev/null | tail -n 1)"
                [[ -z "$reason" ]] || echo "    $reason" ;;
            stopped) stopped+=("$key") ;;
            held) held+=("$key") ;;
            unstarted) unstarted+=("$key") ;;
        esac
    done < "$1"
    ((${#failed[@]} <= 20)) || echo "... and $((${#failed[@]} - 20)) more failed: ls $out/logs/*.failed"
    ((${#stopped[@]})) && echo "stopped (they resume): ${stopped[*]}"
    ((${#held[@]})) && echo "held by another sweep, which runs them: ${held[*]}"
    echo "sweep: $index runs, $finished done, ${#failed[@]} failed$( ((${#stopped[@]} + ${#unstarted[@]})) &&
        printf ', %s stopped (they resume), %s not started' "${#stopped[@]}" "${#unstarted[@]}")$( ((${#held[@]})) &&
        printf ', %s held by another sweep' "${#held[@]}")"
    ((${#failed[@]} + ${#stopped[@]} + ${#unstarted[@]} == 0))
}

if ((summary)); then
    [[ -n "$task_commands" ]] || task_commands="$out/commands.tsv"  # the latest call's runs
    [[ -f "$task_commands" ]] || die "--summary: no $task_commands: give the sweep's --commands FILE"
    summarize "$task_commands" "$array_job"
    exit $?
fi

if [[ -n "$task" ]]; then  # one task of a SLURM array (or run by hand): line $task of its commands file
    [[ -z "$task_commands" ]] || commands="$task_commands"
    [[ -f "$commands" ]] || die "no $commands: run the sweep with --slurm first"
    line="$(sed -n "${task}p" "$commands")"
    [[ -n "$line" ]] || die "--task $task: $commands has $(wc -l < "$commands") lines"
    array_task="${SLURM_ARRAY_JOB_ID:+${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}}"  # as squeue names it
    me="sweep.sh ${array_task:+task $array_task, }pid $$ on $(hostname -s)"
    echo "=== $(date -u '+%F %T') task $task${array_task:+ ($array_task, restart ${SLURM_RESTART_COUNT:-0})} on" \
        "$(hostname -s), code $(git -C "$REPO" describe --always --dirty 2> /dev/null || echo unknown)"
    run_one "${line%%$'\t'*}" "${line#*$'\t'}"; status=$?
    # SIGUSR1 is the job file's notice that the time limit is near. SLURM requeues a task on preemption, a
    # node failure or `scontrol requeue`, never for its time limit: the task puts itself back in the queue.
    if ((status == STOPPED)) && [[ "$stop_signal" == USR1 && -n "$array_task" ]]; then
        echo "requeue $array_task at $(date -u '+%F %T'): its time limit is near;" \
            "it resumes from the checkpoint when it runs again"
        scontrol requeue "$array_task" || echo "FAIL  requeue $array_task: submit the sweep again to resume it"
    fi
    exit $status
fi

# The (env, agent) pairs, in the order they run: the plan's lines, or envs x agents.
pairs=()
if [[ -n "$plan" ]]; then
    [[ -z "$agents$envs" ]] || die "--plan takes the place of --agents and --envs: give one or the other"
    [[ -f "$plan" ]] || die "--plan: no such file '$plan'"
    number=0
    while read -r line; do
        number=$((number + 1)) line="${line%%#*}"
        read -r -a words <<< "$line"
        ((${#words[@]})) || continue
        ((${#words[@]} > 1)) || die "$plan:$number: a line is 'ENV AGENT [AGENT ...]', got '${words[0]}' alone"
        for agent in "${words[@]:1}"; do pairs+=("${words[0]} $agent"); done
    done < "$plan"
    ((${#pairs[@]})) || die "--plan: '$plan' lists no runs"
else
    [[ -n "$agents" && -n "$envs" ]] || die "--agents and --envs (or --plan) are required"
    for env in $envs; do for agent in $agents; do pairs+=("$env $agent"); done; done
fi
[[ -n "$seeds" ]] || die "--seeds is required"
[[ "$workers" =~ ^[1-9][0-9]*$ ]] || die "--workers must be a positive integer, got '$workers'"
[[ "$per_process" =~ ^[1-9][0-9]*$ ]] || die "--seeds-per-process must be a positive integer, got '$per_process'"
for pair in "${pairs[@]}"; do
    agent="${pair#* }"
    [[ -n "${AGENT[$agent]+x}" ]] || die "unknown agent '$agent' (choose from: ${AGENT_NAMES[*]})"
done
for seed in $seeds; do [[ "$seed" =~ ^[0-9]+$ ]] || die "seeds must be integers, got '$seed'"; done


# Seeds that an array task of this --out holds in SLURM's queue (pending, running, requeued): a submission leaves
# them to it, as it leaves a locked seed to its sweep. Each of the out's job files names its commands file
# (sweep.STAMP.sbatch -> commands.STAMP.tsv), and a task's line in it its seeds. Empty where squeue is missing.
declare -A queued=()
if ((slurm)) && command -v squeue > /dev/null; then
    while IFS='|' read -r array_task state job_file; do
        [[ "$job_file" == "$out"/sweep.*.sbatch ]] || continue
        stamp="${job_file#"$out"/sweep.}" stamp="${stamp%.sbatch}"
        line="$(sed -n "${array_task##*_}p" "$out/commands.$stamp.tsv" 2> /dev/null)"
        [[ -n "$line" ]] || continue
        for marker in $(seed_markers "${line%%$'\t'*}"); do queued[$marker]="array task $array_task, ${state,,}"; done
    done < <(squeue -h -r -o '%i|%T|%o' 2> /dev/null)
fi

# One line per run: the seeds not done yet, consecutive ones packed up to $per_process a process. A seed that
# another live sweep holds, or that a queued array task will run, is left to it. Each call writes its own list
# (commands.STAMP.tsv: a local sweep reads it to its end, an array's tasks as long as they run) and copies it to
# commands.tsv, the latest call's, for `--task` and `--summary` by hand.
stamp="$(date +%Y%m%d-%H%M%S)-$$"
commands="$out/commands.$stamp.tsv"
add_run() {  # agent env first count
    local key="$1__$(file_safe "$2")__$3" num_seeds=""
    ((${4} > 1)) && key="$key-$(($3 + $4 - 1))" num_seeds=" --num-seeds $4"
    printf '%s\t%s --env %q --seed %s%s --exp-name %s --runs-dir %q%s\n' "$key" "${AGENT[$1]}" "$2" "$3" \
        "$num_seeds" "$1" "$out/runs/$key" "$( ((${#extra[@]})) && printf ' %q' "${extra[@]}")" >> "$commands"
}
: > "$commands"
left=()  # the seeds left to another sweep or array
for pair in "${pairs[@]}"; do
    env="${pair%% *}" agent="${pair#* }" first="" count=0
    for seed in $(printf '%s\n' $seeds | sort -n -u); do
        name="${agent}__$(file_safe "$env")__$seed" marker="$out/logs/${agent}__$(file_safe "$env")__$seed.done"
        if seed_done "$marker"; then echo "skip  $name (done)"; continue; fi
        holder="${queued[$marker]-}"
        if [[ -n "$holder" ]] || seed_held "$marker"; then
            echo "held  $name (by $holder): left to it"; left+=("$name"); continue
        fi
        if [[ -n "$first" ]] && ((seed == first + count && count < per_process)); then
            count=$((count + 1))
        else
            [[ -n "$first" ]] && add_run "$agent" "$env" "$first" "$count"
            first=$seed count=1
        fi
    done
    [[ -n "$first" ]] && add_run "$agent" "$env" "$first" "$count"
done
total=$(wc -l < "$commands")
cp "$commands" "$out/commands.tsv.$$" && mv -f "$out/commands.tsv.$$" "$out/commands.tsv"
left_note=""
((${#left[@]} == 0)) || left_note="; ${#left[@]} seeds left to another sweep or array that holds them: ${left[*]}"

if ((dry_run)); then cut -f2 "$commands"; rm -f "$commands"; exit 0; fi

# Seconds in a SLURM time limit (M, M:S, H:M:S, D-H, D-H:M or D-H:M:S); fails if it is none of these.
limit_seconds() {
    local n='([0-9]+)' days=0 hours=0 minutes=0 seconds=0
    if [[ "$1" =~ ^$n-$n(:$n)?(:$n)?$ ]]; then
        days=${BASH_REMATCH[1]} hours=${BASH_REMATCH[2]} minutes=${BASH_REMATCH[4]:-0} seconds=${BASH_REMATCH[6]:-0}
    elif [[ "$1" =~ ^$n:$n:$n$ ]]; then hours=${BASH_REMATCH[1]} minutes=${BASH_REMATCH[2]} seconds=${BASH_REMATCH[3]}
    elif [[ "$1" =~ ^$n(:$n)?$ ]]; then minutes=${BASH_REMATCH[1]} seconds=${BASH_REMATCH[3]:-0}
    else return 1; fi
    echo $(( ((10#$days * 24 + 10#$hours) * 60 + 10#$minutes) * 60 + 10#$seconds ))
}

# The time limit a task gets from its partition when the job asks for none: the partition's DefaultTime, or its
# MaxTime where it has none. The partition is --slurm-opts' (the first of a list), else the cluster's default.
# Prints nothing where SLURM cannot say (no scontrol, or no cluster here).
partition_limit() {  # partition name, or "" for the default one
    local shown default max
    shown="$(scontrol show partition ${1:+"$1"} 2> /dev/null)" || return 0
    [[ -n "$1" ]] || shown="$(awk -v RS= '/Default=YES/' <<< "$shown")"
    default="$(grep -o -m1 'DefaultTime=[^ ]*' <<< "$shown")" max="$(grep -o -m1 'MaxTime=[^ ]*' <<< "$shown")"
    default="${default#*=}" max="${max#*=}"
    [[ -n "$default" && "$default" != NONE ]] && echo "$default" || echo "$max"
}

if ((slurm)); then
    if ((total == 0)); then
        echo "sweep: nothing to run: every seed is done" \
            "(a marker in $out/logs${results:+ or a record in $results})$left_note; no job written"
        rm -f "$commands"
        exit 0
    fi
    # --slurm-opts: each option with its value ("--partition cpu" or "--time=01:00:00") on one #SBATCH line.
    sbatch_lines=() time_limit="" partition=""
    for word in $slurm_opts; do
        if [[ "$word" == -* || ${#sbatch_lines[@]} -eq 0 ]]; then sbatch_lines+=("$word"); else sbatch_lines[-1]+=" $word"; fi
    done
    time_option='^(--time[= ]|-t ?)(.+)$' partition_option='^(--partition[= ]|-p ?)([^,]+)'
    for line in "${sbatch_lines[@]}"; do
        [[ "$line" =~ $time_option ]] && time_limit="${BASH_REMATCH[2]}"
        [[ "$line" =~ $partition_option ]] && partition="${BASH_REMATCH[2]}"
    done
    # Without --time the job asks for none, and each task gets its partition's own limit: a limit forced above
    # the partition's MaxTime would leave the array pending for ever (Reason=PartitionTimeLimit).
    limit_from="--time"
    [[ -n "$time_limit" ]] || { time_limit="$(partition_limit "$partition")" limit_from="partition ${partition:-(default)}"; }
    # SIGUSR1 comes a tenth of the limit before it, at most 300 s, at least 10 s: enough for the run's last
    # iteration and checkpoint and the requeue, and a task past its limit still gets KillWait (30 s by
    # default) after SIGTERM. SLURM checks its timers every 30 s and may send it up to 60 s earlier.
    if [[ -z "$time_limit" ]]; then
        lead=300 limit_note="no --time, and SLURM cannot tell the partition's limit here: SIGUSR1 300 s before it"
    elif [[ "${time_limit^^}" =~ ^(UNLIMITED|INFINITE)$ ]]; then
        lead=300 limit_note="$limit_from: no time limit"  # the signal never comes
    else
        limit="$(limit_seconds "$time_limit")" ||
            die "--slurm-opts: '$time_limit' is not a SLURM time limit (M, M:S, H:M:S, D-H, D-H:M or D-H:M:S)"
        lead=$((limit / 10 < 10 ? 10 : limit / 10 > 300 ? 300 : limit / 10))
        limit_note="$limit_from: time limit $time_limit, SIGUSR1 $lead s before it"
    fi

    # The job names the python by its absolute path, checked here: a compute node's own `python`, or a
    # job under --export=NONE (which drops an activated venv), would otherwise run another interpreter.
    python="$(command -v "$PYTHON")" || die "PYTHON='$PYTHON' is not a command: set PYTHON=/path/to/venv/bin/python"
    python="$(cd "$(dirname "$python")" && pwd)/${python##*/}"  # absolute, not resolved: a venv's python is a link
    imports="$("$python" -c 'import torch, gymnasium' 2>&1)" ||
        die "PYTHON=$python cannot import torch and gymnasium ($(tail -n 1 <<< "$imports")):" \
            "set PYTHON=/path/to/venv/bin/python"

    # A submission reads its own copies of the commands and of the code: a later call, or an edit of the
    # tree while the array waits in the queue, cannot change what its tasks run. The code is a clone of
    # this commit with the tree's uncommitted changes to tracked files, so the runs' records name the
    # commit (and, if so, that it had changes) as a local run's would; untracked files stay out.
    job="$out/sweep.$stamp.sbatch" code="$out/code.$stamp" summary_job="$out/summary.$stamp.sbatch"
    commit="$(git -C "$REPO" rev-parse --verify --quiet HEAD)" ||
        die "--slurm: $REPO is not a git checkout, and the tasks run a copy of its commit"
    git clone --quiet --shared --no-checkout "$REPO" "$code" && git -C "$code" checkout --quiet --detach "$commit" ||
        die "--slurm: could not copy commit $commit to $code"
    if ! git -C "$REPO" diff --quiet HEAD; then
        git -C "$REPO" diff --binary HEAD | git -C "$code" apply ||
            die "--slurm: could not copy the uncommitted changes to $code"
        echo "note: the tasks run the uncommitted changes to" \
            "$(git -C "$REPO" diff --name-only HEAD | paste -sd ' ') too (their records say dirty)"
    fi
    sweep_call="PYTHON=$(printf %q "$python") exec bash $(printf %q "$code/scripts/sweep.sh") --out $(printf %q "$out")$(
        [[ -n "$results" ]] && printf ' --results %q' "$results") --commands $(printf %q "$commands")"
    cat > "$job" <<EOF
#!/usr/bin/env bash
#SBATCH --job-name=ee-rl-sweep
#SBATCH --array=1-$total$( ((workers_given)) && printf '%%%s' "$workers")
#SBATCH --cpus-per-task=1
#SBATCH --output=$out/logs/slurm-%A_%a.out
#SBATCH --open-mode=append
#SBATCH --signal=B:USR1@$lead
#SBATCH --requeue
$( ((${#sbatch_lines[@]})) && printf '#SBATCH %s\n' "${sbatch_lines[@]}")
# Each task runs the code submitted (commit $commit, copied to code.$stamp) with the python checked then.
# SIGUSR1 $lead s before the time limit ($limit_note): the run writes its checkpoint and the task requeues itself.
$sweep_call --task "\$SLURM_ARRAY_TASK_ID"
EOF
    # After the array's last task, however each ended, one short job writes the sweep's summary.
    summary_lines=()
    for line in "${sbatch_lines[@]}"; do [[ "$line" =~ $time_option ]] || summary_lines+=("$line"); done
    cat > "$summary_job" <<EOF
#!/usr/bin/env bash
#SBATCH --job-name=ee-rl-sweep-summary
#SBATCH --cpus-per-task=1
#SBATCH --time=00:01:00
$( ((${#summary_lines[@]})) && printf '#SBATCH %s\n' "${summary_lines[@]}")
# Submitted with --dependency=afterany:ARRAY --output=$out/logs/summary-ARRAY.txt: the account of the array's runs.
$sweep_call --summary --job "\$1"
EOF
    mkdir -p "$out/logs"
    echo "wrote $job: $total tasks, commit ${commit:0:7}, python $python ($limit_note)$left_note"
    if ((submit)); then
        command -v sbatch > /dev/null || die "--submit: no sbatch here; submit $job from a SLURM login node"
        submitted="$(sbatch "$job")" || exit $?
        echo "$submitted"
        array_job="${submitted##* }"
        sbatch --dependency="afterany:$array_job" --output="$out/logs/summary-$array_job.txt" "$summary_job" \
            "$array_job" > /dev/null && echo "its summary, once its last task ends: $out/logs/summary-$array_job.txt" ||
            echo "note: the summary job was not submitted: run 'sweep.sh --out $out --commands $commands --summary'"
    fi
    exit 0
fi

# Local back end: at most $workers runs at a time, each on one torch thread. SIGTERM or SIGUSR1 goes on
# to the running runs (each writes its checkpoint) and starts no more.
stopping=0
while IFS=$'\t' read -r key _; do rm -f "$out/logs/$key".{failed,stopped}; done < "$commands"  # an earlier sweep's
trap 'stopping=1; kill -TERM $(jobs -rp) 2> /dev/null' TERM USR1
while IFS=$'\t' read -r key cmd; do
    while ((!stopping)) && (($(jobs -rp | wc -l) >= workers)); do wait -n; done
    ((stopping)) && break
    run_one "$key" "$cmd" &
done < "$commands"
while [[ -n "$(jobs -rp)" ]]; do wait; done
summarize "$commands" ""; status=$?
[[ -z "$left_note" ]] || echo "${left_note#; }"
rm -f "$commands"
exit $status
