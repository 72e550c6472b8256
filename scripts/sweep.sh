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
# path the local back end takes. The array asks SLURM for --requeue and for SIGUSR1 five minutes before
# a task's time limit (--signal=B:USR1@300), which the run answers with a checkpoint; a requeued task
# then resumes it. --workers N becomes the array's %N throttle; the time limit is 24:00:00 unless
# --slurm-opts gives --time.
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
SLURM_TIME_DEFAULT="24:00:00"  # a task's limit unless --slurm-opts gives --time; a run cut by it resumes on requeue
PYTHON="${PYTHON:-python}"
die() { echo "sweep.sh: error: $*" >&2; exit 2; }

agents="" envs="" plan="" seeds="" workers=1 workers_given=0 per_process=1 out="" results="" task_commands="" dry_run=0 slurm=0 submit=0 slurm_opts="" task=""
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

# One run: skip it if all its seeds are done; continue it with --resume if it left a checkpoint (a
# kill, the end of a session, a SLURM time limit or preemption), else set aside its partial events and
# start it. SIGTERM or SIGUSR1 to the sweep goes on to the run, which then writes its checkpoint and
# stops. Mark it done (each of its seeds), stopped or failed.
run_one() {
    local key="$1" cmd="$2" marker pending=0 checkpoint child status stopped=0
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
    (cd "$REPO" && OMP_NUM_THREADS=1 eval "exec $PYTHON $cmd") >> "$out/logs/$key.log" 2>&1 &
    child=$!
    trap 'stopped=1; kill -TERM "$child" 2> /dev/null' TERM USR1
    wait "$child"; status=$?
    while kill -0 "$child" 2> /dev/null; do wait "$child"; status=$?; done  # a signal ended the wait, not the run
    trap - TERM USR1
    if ((status == 0)); then
        for marker in $(seed_markers "$key"); do touch "$marker"; done; echo "done  $key"
        if [[ -n "$results" ]]; then
            (cd "$REPO" && eval "$PYTHON scripts/records.py $(printf %q "$out/runs/$key") --out $(printf %q "$results")") \
                >> "$out/logs/$key.log" 2>&1 || echo "FAIL  $key: no record made (see $out/logs/$key.log)"
        fi
    elif ((stopped)); then
        touch "$out/logs/$key.stopped"; echo "stop  $key (its checkpoint is kept: a restarted sweep resumes it)"; return 1
    else
        touch "$out/logs/$key.failed"; echo "FAIL  $key (see $out/logs/$key.log)"; return 1
    fi
}

if [[ -n "$task" ]]; then  # one task of a SLURM array (or run by hand): line $task of its commands file
    [[ -z "$task_commands" ]] || commands="$task_commands"
    [[ -f "$commands" ]] || die "no $commands: run the sweep with --slurm first"
    line="$(sed -n "${task}p" "$commands")"
    [[ -n "$line" ]] || die "--task $task: $commands has $(wc -l < "$commands") lines"
    run_one "${line%%$'\t'*}" "${line#*$'\t'}"
    exit $?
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

# One line per run: the seeds not done yet, consecutive ones packed up to $per_process a process.
add_run() {  # agent env first count
    local key="$1__$2__$3" num_seeds=""
    ((${4} > 1)) && key="$1__$2__$3-$(($3 + $4 - 1))" num_seeds=" --num-seeds $4"
    printf '%s\t%s --env %q --seed %s%s --exp-name %s --runs-dir %q%s\n' "$key" "${AGENT[$1]}" "$2" "$3" \
        "$num_seeds" "$1" "$out/runs/$key" "$( ((${#extra[@]})) && printf ' %q' "${extra[@]}")" >> "$commands"
}
: > "$commands"
for pair in "${pairs[@]}"; do
    env="${pair%% *}" agent="${pair#* }" first="" count=0
    for seed in $(printf '%s\n' $seeds | sort -n -u); do
        if seed_done "$out/logs/${agent}__${env}__$seed.done"; then echo "skip  ${agent}__${env}__$seed (done)"; continue; fi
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

if ((dry_run)); then cut -f2 "$commands"; exit 0; fi

if ((slurm)); then
    # A submission reads its own frozen copy of the commands: a later call cannot change a queued array.
    stamp="$(date +%Y%m%d-%H%M%S)-$$"
    frozen="$out/commands.$stamp.tsv" job="$out/sweep.$stamp.sbatch"
    cp "$commands" "$frozen"
    # --slurm-opts: each option with its value ("--partition cpu" or "--time=01:00:00") on one #SBATCH line.
    sbatch_lines=() time_given=0
    for word in $slurm_opts; do
        if [[ "$word" == -* || ${#sbatch_lines[@]} -eq 0 ]]; then sbatch_lines+=("$word"); else sbatch_lines[-1]+=" $word"; fi
        [[ "$word" == --time* || "$word" == -t* ]] && time_given=1
    done
    ((time_given)) || sbatch_lines+=("--time=$SLURM_TIME_DEFAULT")
    cat > "$job" <<EOF
#!/usr/bin/env bash
#SBATCH --job-name=ee-rl-sweep
#SBATCH --array=1-$total$( ((workers_given)) && printf '%%%s' "$workers")
#SBATCH --cpus-per-task=1
#SBATCH --output=$out/logs/slurm-%A_%a.out
#SBATCH --signal=B:USR1@300
#SBATCH --requeue
$(printf '#SBATCH %s\n' "${sbatch_lines[@]}")
PYTHON=$(printf %q "$PYTHON") exec bash $(printf %q "$REPO/scripts/sweep.sh") --out $(printf %q "$out")$( [[ -n "$results" ]] && printf ' --results %q' "$results") --commands $(printf %q "$frozen") --task "\$SLURM_ARRAY_TASK_ID"
EOF
    mkdir -p "$out/logs"
    echo "wrote $job: $total tasks"
    if ((submit)); then
        command -v sbatch > /dev/null || die "--submit: no sbatch here; submit $job from a SLURM login node"
        sbatch "$job"
    fi
    exit $?
fi

# Local back end: at most $workers runs at a time, each on one torch thread. SIGTERM or SIGUSR1 goes on
# to the running runs (each writes its checkpoint) and starts no more.
failed=0 stopped=0 unstarted=0 stopping=0
while IFS=$'\t' read -r key _; do rm -f "$out/logs/$key.failed" "$out/logs/$key.stopped"; done < "$commands"  # an earlier sweep's
trap 'stopping=1; kill -TERM $(jobs -rp) 2> /dev/null' TERM USR1
while IFS=$'\t' read -r key cmd; do
    while ((!stopping)) && (($(jobs -rp | wc -l) >= workers)); do wait -n; done
    ((stopping)) && break
    run_one "$key" "$cmd" &
done < "$commands"
while [[ -n "$(jobs -rp)" ]]; do wait; done
while IFS=$'\t' read -r key _; do
    if [[ -e "$out/logs/$key.failed" ]]; then echo "failed: $key"; failed=$((failed + 1))
    elif [[ -e "$out/logs/$key.stopped" ]]; then echo "stopped: $key"; stopped=$((stopped + 1))
    else
        for marker in $(seed_markers "$key"); do seed_done "$marker" || { unstarted=$((unstarted + 1)); break; }; done
    fi
done < "$commands"
echo "sweep: $total runs, $((total - failed - stopped - unstarted)) done, $failed failed$( ((stopped + unstarted)) &&
    printf ', %s stopped (they resume), %s not started' "$stopped" "$unstarted")"
((failed + stopped + unstarted == 0))
