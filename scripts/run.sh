#!/usr/bin/env bash
# Run the simulated device: the 125 Hz node graph of one or two actuators, recorded to a bag, with
# the tracking metrics and a plot at the end.
#
# Usage: scripts/run.sh [--duration S] [--scenario step|sine|exercise] [--controller smc|smcbndo|pid]
#                       [--plant nominal|C1|C2|C3|FILE.yaml] [--actuators thumb[,fingers]]
#                       [--bag DIR] [--seed N] [--param NODE:NAME:=VALUE ...] [--faults PLAN.yaml]
#                       [--json]
#
#   Default: SMCBNDO tracking the paper's sine (eq. 45, 15 mm) on plant C1 for 20 s, actuator thumb.
#   --duration S     scenario time [s], >= 2 (the metrics use t >= 1 s and the last 2 s); default 20
#   --scenario       step | sine | exercise (pam_controller/sim/scenarios.py); default sine
#   --controller     smc | smcbndo | pid; default smcbndo
#   --plant          simulated plant coefficients: nominal | evaluation | C1 | C2 | C3 | FILE.yaml
#   --actuators      comma-separated chains, each in its own namespace: thumb, fingers; default thumb
#   --bag DIR        bag directory to create (must not exist); default runs/<timestamp>/bag
#   --seed N         sensor noise seeds (LVDT, pressure sensor); default: random (in the node logs)
#   --param NODE:NAME:=VALUE  one more '-p NAME:=VALUE' for NODE (plant, epv, lvdt, pressure_sensor,
#                    observer, safety, controller, reference, recorder) of every chain, after the others;
#                    repeatable. E.g. --param controller:smc.pressure_loop_gain:=0.0 (the graph then
#                    no longer runs what scripts/simulate simulates)
#   --faults PLAN.yaml  inject the fault plan's timed actions (set a fault switch, e-stop, re-arm,
#                    kill a node; pam_controller/fault_plan.py, docs/SAFETY.md) into the running
#                    graph, each marked on experiment/marker in the bag; checked before anything
#                    starts (exit 2 if bad). A node the plan kills is reported, not an error.
#   --json           print one JSON document on stdout (logs stay on stderr)
#   -h, --help       this text
#
# What it does: bootstraps (scripts/setup.sh --quiet: silent when nothing is to be done), sources
# scripts/env.sh, picks a private ROS_DOMAIN_ID (unless ROS_DOMAIN_ID is set) with
# ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, and starts every node as its own process ('ros2 run' if
# there is a ros2 CLI, else the same installed executable pam_ws/install/<pkg>/lib/<pkg>/<exe>),
# with its params file from share/<pkg>/config and '-p name:=value' overrides that make the graph
# run what 'scripts/simulate --rate 125' simulates (pam_controller/tools/run_graph.py plan):
#   /recorder                     first, records /<actuator>/* and /diagnostics to the bag
#   /<actuator>/plant epv lvdt pressure_sensor [observer, smcbndo only] safety controller
#                                 (safety: the supervisor; the start-up probe arms every chain once
#                                 the reference nodes are up: the run is the deliberate arming)
#   /<actuator>/reference         last, once the chain is up (its scenario starts 3 s later)
# The run's clock starts when the graph is up (a measurement went through every chain and the
# recorder subscribes to every topic), so start-up does not eat the run. At the end every node gets
# SIGINT (the recorder last, so that it gets everything, then it closes the bag); a node that has
# not exited within 10 s is reported and killed. Ctrl-C (or SIGTERM/SIGHUP) does the same at any
# time. Then the metrics (the keys of 'scripts/simulate --json', per actuator) are computed from the
# bag (python -m pam_controller.tools.run_report) and a plot is written next to the bag.
#
# Files (run dir = the bag's parent):  bag/  tracking.png  report.json  run.json (settings, pids,
#   exit codes, CPU)  logs/<actuator>.<node>.log (each node's stdout/stderr), logs/ros/ (ROS log
#   files), logs/published/ (what each node published, to count messages lost).
# Environment: PAM_EXECUTOR=events|single (default events, pam_graph/node_main.py); PAM_NODE_NICE=N
#   runs every node at nice N (e.g. -10, if allowed: the 125 Hz chain before background work).
#   PAM_RT_PRIORITY=auto|off|1..98 (default auto; see docs/BENCHMARKS.md): the executor threads
#   and the middleware's receive threads of the chain nodes (not the recorder; not the
#   middleware's other threads: pam_graph/node_main.py says why; PAM_RT_RECEIVE=0 leaves the
#   receive threads out) run under the
#   real-time policy SCHED_FIFO at this priority (auto: 10 where the kernel allows it, i.e. root or
#   CAP_SYS_NICE / an rtprio limit; otherwise off, and said so). They sleep between events, so they
#   only pre-empt other work while they have a sample to process. Why: on a 2-core machine with
#   other work, the scheduler otherwise delays a node by tens of ms now and then, longer than the
#   24 ms the controller's watchdog tolerates (docs/BENCHMARKS.md, load test).
#   PAM_CHAIN_CPUS=LIST (default unset: any CPU) runs the chain nodes on these CPUs only (taskset
#   -c LIST, e.g. 1); the recorder stays free. See docs/BENCHMARKS.md, "fourth session".
#   PAM_CPU_LATENCY=auto|off|N (default auto: 0 where /dev/cpu_dma_latency is writable, i.e. root):
#   for the run, a PM QoS request that idle CPUs wake within N us (0: they poll instead of
#   halting; pam_graph/cpu_latency.py). On this VM a halted CPU made every DDS hop 3x slower.
# Exit codes: 0 ok; 1 a node failed, did not stop cleanly, or the report failed; 2 bad usage;
#   130 interrupted (the nodes are still stopped cleanly and the bag is closed).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SCENARIOS=(step sine exercise)
CONTROLLERS=(smc smcbndo pid)
PLANTS=(nominal evaluation C1 C2 C3)
ACTUATOR_NAMES=(thumb fingers)
STOP_TIMEOUT_S=10
RECORDER_STOP_TIMEOUT_S=30
STARTUP_TIMEOUT_S=90

log() { echo "[run] $*" >&2; }
usage() { awk 'NR > 1 && !/^#/ { exit } NR > 1 { sub(/^# ?/, ""); print }' "${BASH_SOURCE[0]}"; }
usage_error() {
  echo "run.sh: error: $*" >&2
  echo "usage: scripts/run.sh [--duration S] [--scenario S] [--controller C] [--plant P] [--actuators A[,B]] [--bag DIR] [--seed N] [--param NODE:NAME:=VALUE] [--faults PLAN.yaml] [--json]; see --help" >&2
  exit 2
}
join_by() { local sep="$1" out=""; shift; for x in "$@"; do out+="${out:+$sep}$x"; done; echo "$out"; }
contains() { local x="$1"; shift; local e; for e in "$@"; do [[ "$e" == "$x" ]] && return 0; done; return 1; }

# ---- arguments ------------------------------------------------------------------------------
DURATION=20
SCENARIO=sine
CONTROLLER=smcbndo
PLANT=C1
ACTUATORS_ARG=thumb
BAG=""
SEED=""
JSON=0
PARAMS=()
FAULT_PLAN=""
NODE_NAMES=(plant epv lvdt pressure_sensor observer safety controller reference recorder)
while (($#)); do
  opt="$1"
  value=""
  has_value=0
  if [[ "$opt" == --*=* ]]; then
    value="${opt#*=}"; opt="${opt%%=*}"; has_value=1
  fi
  case "$opt" in
    -h | --help) usage; exit 0 ;;
    --json) ((has_value == 0)) || usage_error "--json takes no value"; JSON=1; shift; continue ;;
    --duration | --scenario | --controller | --plant | --actuators | --bag | --seed | --param | --faults)
      if ((has_value == 0)); then
        (($# >= 2)) || usage_error "$opt needs a value"
        value="$2"; shift
      fi
      shift ;;
    *) usage_error "unknown option '$1'; valid: --duration --scenario --controller --plant --actuators --bag --seed --param --faults --json --help" ;;
  esac
  case "$opt" in
    --duration) DURATION="$value" ;;
    --scenario) SCENARIO="$value" ;;
    --controller) CONTROLLER="$value" ;;
    --plant) PLANT="$value" ;;
    --actuators) ACTUATORS_ARG="$value" ;;
    --bag) BAG="$value" ;;
    --seed) SEED="$value" ;;
    --faults) [[ -f "$value" ]] || usage_error "--faults: no such file '$value'"; FAULT_PLAN="$(cd "$(dirname "$value")" && pwd)/$(basename "$value")" ;;
    --param)
      [[ "$value" =~ ^([a-z_]+):([A-Za-z0-9_.]+):=(.+)$ ]] || usage_error "--param: '$value' is not NODE:NAME:=VALUE"
      contains "${BASH_REMATCH[1]}" "${NODE_NAMES[@]}" || usage_error "--param: unknown node '${BASH_REMATCH[1]}'; valid: $(join_by ", " "${NODE_NAMES[@]}")"
      PARAMS+=("$value") ;;
  esac
done

if ! [[ "$DURATION" =~ ^[0-9]+([.][0-9]*)?$ ]] || ! awk -v d="$DURATION" 'BEGIN { exit !(d >= 2 && d <= 86400) }'; then
  usage_error "--duration: '$DURATION' is not a number of seconds in [2, 86400] (the metrics use t >= 1 s and the last 2 s)"
fi
contains "$SCENARIO" "${SCENARIOS[@]}" || usage_error "--scenario: unknown '$SCENARIO'; valid: $(join_by ", " "${SCENARIOS[@]}")"
contains "$CONTROLLER" "${CONTROLLERS[@]}" || usage_error "--controller: unknown '$CONTROLLER'; valid: $(join_by ", " "${CONTROLLERS[@]}")"
if ! contains "$PLANT" "${PLANTS[@]}"; then
  [[ "$PLANT" == *.yaml || "$PLANT" == *.yml ]] || usage_error "--plant: unknown '$PLANT'; valid: $(join_by ", " "${PLANTS[@]}") or a FILE.yaml"
  [[ -f "$PLANT" ]] || usage_error "--plant: no such file '$PLANT'; valid: $(join_by ", " "${PLANTS[@]}") or a FILE.yaml"
fi
IFS=, read -r -a ACTUATORS <<< "$ACTUATORS_ARG"
((${#ACTUATORS[@]})) || usage_error "--actuators: empty; valid: $(join_by ", " "${ACTUATOR_NAMES[@]}") (comma-separated)"
for a in "${ACTUATORS[@]}"; do
  contains "$a" "${ACTUATOR_NAMES[@]}" || usage_error "--actuators: unknown '$a'; valid: $(join_by ", " "${ACTUATOR_NAMES[@]}") (comma-separated)"
done
[[ "$(printf '%s\n' "${ACTUATORS[@]}" | sort | uniq -d)" == "" ]] || usage_error "--actuators: '$ACTUATORS_ARG' names an actuator twice"
if [[ -n "$SEED" ]]; then
  [[ "$SEED" =~ ^[0-9]{1,15}$ ]] || usage_error "--seed: '$SEED' is not a whole number >= 0"
fi
if [[ -z "$BAG" ]]; then
  RUN_DIR="$PWD/runs/$(date +%Y%m%d_%H%M%S)"
  suffix=0
  base="$RUN_DIR"
  while [[ -e "$RUN_DIR" ]]; do suffix=$((suffix + 1)); RUN_DIR="${base}_$suffix"; done
  BAG="$RUN_DIR/bag"
else
  BAG="${BAG%/}"
  [[ ! -e "$BAG" ]] || usage_error "--bag: '$BAG' exists already; give a new directory"
  mkdir -p "$(dirname "$BAG")" 2> /dev/null || usage_error "--bag: cannot create the parent of '$BAG'"
  BAG="$(cd "$(dirname "$BAG")" && pwd)/$(basename "$BAG")"
  RUN_DIR="$(dirname "$BAG")"
  for f in logs tracking.png report.json run.json; do
    [[ ! -e "$RUN_DIR/$f" ]] || usage_error "--bag: '$RUN_DIR' holds another run's $f; put the bag in a new directory"
  done
fi

# ---- environment ----------------------------------------------------------------------------
USER_DOMAIN_ID="${ROS_DOMAIN_ID:-}"
# Bootstrap quietly (prints only when it does something), on stderr so that --json stays clean.
"$ROOT/scripts/setup.sh" --quiet >&2 || { log "ERROR: scripts/setup.sh failed (see above)"; exit 1; }
# shellcheck source=scripts/env.sh
source "$ROOT/scripts/env.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
unset ROS_LOCALHOST_ONLY ROS_STATIC_PEERS
if [[ -n "$USER_DOMAIN_ID" ]]; then
  export ROS_DOMAIN_ID="$USER_DOMAIN_ID"
else
  # A private domain: 215..232 (valid on Linux, clear of the ephemeral ports and of the 1..101 that
  # env.sh and test.sh use), one per concurrent run, claimed with a lock held (also by the nodes,
  # which inherit it) for as long as the run lives.
  lock_dir="${XDG_RUNTIME_DIR:-/tmp}/pam_ws_domains"
  mkdir -p "$lock_dir"
  ROS_DOMAIN_ID=""
  offset=$((RANDOM % 18))
  for i in $(seq 0 17); do
    id=$((215 + (offset + i) % 18))
    exec {DOMAIN_LOCK_FD}> "$lock_dir/$id.lock"
    if flock -n "$DOMAIN_LOCK_FD"; then ROS_DOMAIN_ID="$id"; break; fi
    exec {DOMAIN_LOCK_FD}>&-
  done
  [[ -n "$ROS_DOMAIN_ID" ]] || { log "ERROR: no free private ROS_DOMAIN_ID in 215..232 (18 runs at once?); set ROS_DOMAIN_ID"; exit 1; }
  export ROS_DOMAIN_ID
fi

INSTALL="$ROOT/pam_ws/install"
LOG_DIR="$RUN_DIR/logs"
PLOT="$RUN_DIR/tracking.png"
REPORT="$RUN_DIR/report.json"
RUN_JSON="$RUN_DIR/run.json"
RUN_ID="$(basename "$RUN_DIR")-$$"
mkdir -p "$LOG_DIR/ros" "$LOG_DIR/published"
export ROS_LOG_DIR="$LOG_DIR/ros"
export PAM_PUBLISH_LOG_DIR="$LOG_DIR/published"
export PAM_RUN_ID="$RUN_ID"
export PYTHONUNBUFFERED=1
# rclpy's EventsExecutor in every node (pam_graph/node_main.py): half the CPU of the default
# SingleThreadedExecutor, whose Python wait-set rebuild per callback dominated every node's load
# (scripts/bench_graph.py compares them). PAM_EXECUTOR=single scripts/run.sh for rclpy's default.
export PAM_EXECUTOR="${PAM_EXECUTOR:-events}"
if [[ -n "${PAM_NODE_NICE:-}" ]]; then
  [[ "$PAM_NODE_NICE" =~ ^-?[0-9]+$ ]] || { log "ERROR: PAM_NODE_NICE='$PAM_NODE_NICE' is not a whole number"; exit 2; }
  if [[ "$(nice -n "$PAM_NODE_NICE" nice 2> /dev/null)" != "$(($(nice) + PAM_NODE_NICE))" ]]; then
    log "warning: PAM_NODE_NICE=$PAM_NODE_NICE is not fully allowed here (below 0 needs CAP_SYS_NICE)"
  fi
fi
RT_REQUEST="${PAM_RT_PRIORITY:-auto}"
RT_PRIORITY=""  # what the chain nodes get in PAM_RT_PRIORITY (empty: normal priority)
case "$RT_REQUEST" in
  off) ;;
  auto) if chrt -f 10 true 2> /dev/null; then RT_PRIORITY=10; else log "note: real-time scheduling not permitted here: chain nodes run at normal priority"; fi ;;
  # (executor threads only: whole processes under SCHED_FIFO livelocked once; docs/BENCHMARKS.md)
  *)
    [[ "$RT_REQUEST" =~ ^[0-9]+$ ]] && ((RT_REQUEST >= 1 && RT_REQUEST <= 98)) \
      || { log "ERROR: PAM_RT_PRIORITY='$RT_REQUEST': valid: auto, off, 1..98"; exit 2; }
    chrt -f "$RT_REQUEST" true 2> /dev/null || { log "ERROR: PAM_RT_PRIORITY=$RT_REQUEST: SCHED_FIFO not permitted here (needs CAP_SYS_NICE or an rtprio limit); use auto or off"; exit 2; }
    RT_PRIORITY="$RT_REQUEST" ;;
esac
unset PAM_RT_PRIORITY  # set per node by start_node (the recorder and the tools get none)
CHAIN_CPUS="${PAM_CHAIN_CPUS:-}"
if [[ -n "$CHAIN_CPUS" ]]; then
  taskset -c "$CHAIN_CPUS" true 2> /dev/null \
    || { log "ERROR: PAM_CHAIN_CPUS='$CHAIN_CPUS': not a CPU list this machine can run on (taskset -c; CPUs $(taskset -cp $$ | sed 's/.*: //'))"; exit 2; }
fi
# CPU wake-up latency (pam_graph/cpu_latency.py): while the graph runs, a PM QoS request keeps idle
# CPUs polling instead of halting; a halted virtual CPU waits for its host to run it again.
LATENCY_REQUEST="${PAM_CPU_LATENCY:-auto}"
CPU_LATENCY_US=""  # the request held during the run (empty: none)
case "$LATENCY_REQUEST" in
  off) ;;
  auto) if [[ -w /dev/cpu_dma_latency ]]; then CPU_LATENCY_US=0; else log "note: /dev/cpu_dma_latency not writable here: idle CPUs may halt between samples"; fi ;;
  *)
    [[ "$LATENCY_REQUEST" =~ ^[0-9]+$ ]] || { log "ERROR: PAM_CPU_LATENCY='$LATENCY_REQUEST': valid: auto, off, a whole number of us"; exit 2; }
    [[ -w /dev/cpu_dma_latency ]] || { log "ERROR: PAM_CPU_LATENCY=$LATENCY_REQUEST: /dev/cpu_dma_latency is not writable here (needs root); use auto or off"; exit 2; }
    CPU_LATENCY_US="$LATENCY_REQUEST" ;;
esac
LATENCY_PID=""
if command -v ros2 > /dev/null 2>&1; then LAUNCHER="ros2 run"; else LAUNCHER="installed executables"; fi
CLK_TCK="$(getconf CLK_TCK)"
NAMESPACES=()
for a in "${ACTUATORS[@]}"; do NAMESPACES+=("/$a"); done

# The per-node overrides (exit 2 with the valid values for a bad --plant file, ...).
plan_text="$(python -m pam_controller.tools.run_graph plan --scenario "$SCENARIO" \
  --controller "$CONTROLLER" --plant "$PLANT")" || exit $?
OVR_plant=() OVR_epv=() OVR_lvdt=() OVR_pressure_sensor=() OVR_observer=() OVR_controller=() OVR_reference=()
OVR_recorder=() OVR_safety=()
eval "$plan_text"
if [[ -n "$FAULT_PLAN" ]]; then  # a bad plan stops the run here, before any node starts
  python -m pam_controller.tools.fault_plan check "$FAULT_PLAN" --actuators "$(join_by , "${ACTUATORS[@]}")" \
    --duration "$DURATION" || { rc=$?; ((rc == 2)) && echo "run.sh: error: --faults: see above" >&2; exit "$rc"; }
fi
# This shared 2-core VM stalls the whole graph now and then (every topic without a message for
# 0.1-0.35 s at once, also on an idle machine, with or without real-time priority; docs/SAFETY.md);
# each such gap would latch the chain (smc_node latch_after_s 0: every stale vent needs a re-arm).
# Gaps up to 0.5 s then vent and resume by themselves (pam_controller/safety.py); longer ones latch.
OVR_controller+=(-p latch_after_s:=0.5)
log "stale gaps up to 0.5 s vent and resume without a re-arm (latch_after_s:=0.5; docs/SAFETY.md)"
for p in "${PARAMS[@]}"; do  # --param NODE:NAME:=VALUE, after the plan's overrides (the last wins)
  node="${p%%:*}"
  declare -n ovr="OVR_$node"
  ovr+=(-p "${p#*:}")
  unset -n ovr
  log "extra parameter for every $node: ${p#*:}"
done

# ---- processes ------------------------------------------------------------------------------
PIDS=()     # every node's pid, in start order
NAMES=()    # its name, e.g. /thumb/plant
CODES=()    # exit code once collected ("" while running)
RECORDER_INDEX=""
PROBE_PID=""
INTERRUPTED=0
STOPPED=0
STATUS=0

is_alive() {  # pid: running (a zombie counts as exited)
  local stat
  [[ "$1" =~ ^[0-9]+$ ]] || return 1  # no pid (/proc//stat would be the machine's /proc/stat)
  stat="$(cat "/proc/$1/stat" 2> /dev/null)" || return 1
  stat="${stat##*) }"
  [[ "${stat%% *}" != Z ]]
}

params_file() {  # exe -> its params file in share/<pkg>/config
  case "$1" in
    plant_node | epv_node | lvdt_node | pressure_sensor_node) echo "$INSTALL/pam_hw_sim/share/pam_hw_sim/config/$1.yaml" ;;
    observer_node) echo "$INSTALL/pam_controller/share/pam_controller/config/observer.yaml" ;;
    smc_node) echo "$INSTALL/pam_controller/share/pam_controller/config/smc.yaml" ;;
    safety_node) echo "$INSTALL/pam_controller/share/pam_controller/config/safety.yaml" ;;
    reference_node) echo "$INSTALL/pam_controller/share/pam_controller/config/reference.yaml" ;;
    recorder_node) echo "$INSTALL/pam_controller/share/pam_controller/config/recorder.yaml" ;;
  esac
}

start_node() {  # namespace pkg exe name [ros args...]
  local ns="$1" pkg="$2" exe="$3" name="$4"
  shift 4
  local full="${ns%/}/$name" logfile cmd
  logfile="$LOG_DIR/$(echo "${full#/}" | tr / .).log"
  if [[ "$LAUNCHER" == "ros2 run" ]]; then cmd=(ros2 run "$pkg" "$exe"); else cmd=("$INSTALL/$pkg/lib/$pkg/$exe"); fi
  [[ "$LAUNCHER" == "ros2 run" || -x "${cmd[0]}" ]] || { log "ERROR: ${cmd[0]} not found: is pam_ws built (scripts/setup.sh)?"; return 1; }
  [[ -z "${PAM_NODE_NICE:-}" ]] || cmd=(nice -n "$PAM_NODE_NICE" "${cmd[@]}")
  # Real time for the chain's executor threads (node_main.py); the recorder buffers (QoS depth)
  # and writes to disk at normal priority.
  local rt="off"
  [[ -z "$RT_PRIORITY" || "$exe" == recorder_node ]] || rt="$RT_PRIORITY"
  cmd=(env "PAM_RT_PRIORITY=$rt" "${cmd[@]}")
  [[ -z "$CHAIN_CPUS" || "$exe" == recorder_node ]] || cmd=(taskset -c "$CHAIN_CPUS" "${cmd[@]}")
  # setsid: a session of its own, so that a Ctrl-C in the terminal reaches only this script, which
  # then stops the nodes in order (recorder last).
  setsid "${cmd[@]}" --ros-args -r "__ns:=$ns" --params-file "$(params_file "$exe")" "$@" \
    < /dev/null > "$logfile" 2>&1 &
  PIDS+=($!)
  NAMES+=("$full")
  CODES+=("")
}

collect() {  # index: record the exit code of an exited node
  local i="$1" code=0
  [[ -z "${CODES[$i]}" ]] || return 0
  wait "${PIDS[$i]}" 2> /dev/null || code=$?
  CODES[i]="$code"
}

find_dead_node() {  # sets DEAD to "name (exit code, log)" of a node that exited on its own
  local i
  DEAD=""
  DEAD_INDEX=""
  for i in "${!PIDS[@]}"; do
    if [[ -z "${CODES[$i]}" ]] && ! is_alive "${PIDS[$i]}"; then
      collect "$i"
      DEAD="${NAMES[$i]} (exit code ${CODES[$i]}; log: $(log_of "$i"))"
      DEAD_INDEX="$i"
      return 0
    fi
  done
  return 1
}

log_of() { echo "$LOG_DIR/$(echo "${NAMES[$1]#/}" | tr / .).log"; }

FAULTS_PID=""  # the fault-plan injector (--faults), while it runs
FAULTS_CODE=""
planned_kill() {  # index: true if the fault plan killed this node (it says so before the signal)
  [[ -n "$FAULT_PLAN" ]] && grep -qx "killing ${NAMES[$1]} ${PIDS[$1]}" "$LOG_DIR/fault_plan.out" 2> /dev/null
}

signal_and_wait() {  # timeout_s index...: SIGINT, wait, report and kill those still running
  local timeout="$1" i deadline still
  shift
  for i in "$@"; do
    [[ -n "${CODES[$i]}" ]] || ! is_alive "${PIDS[$i]}" || kill -INT "${PIDS[$i]}" 2> /dev/null || true
  done
  deadline=$((SECONDS + timeout))
  while :; do
    still=()
    for i in "$@"; do
      if [[ -z "${CODES[$i]}" ]]; then
        if is_alive "${PIDS[$i]}"; then still+=("$i"); else collect "$i"; fi
      fi
    done
    ((${#still[@]})) || break
    if ((SECONDS >= deadline)); then
      for i in "${still[@]}"; do
        log "ERROR: ${NAMES[$i]} (pid ${PIDS[$i]}) did not exit within ${timeout} s of SIGINT: killing it (log: $(log_of "$i"))"
        kill -KILL "${PIDS[$i]}" 2> /dev/null || true
        collect "$i"
        CODES[i]="killed"
      done
      break
    fi
    sleep 0.1 || true
  done
}

cpu_ticks() {  # pid: utime + stime [clock ticks] of the process and its descendants
  local pid="$1" stat fields child total=0
  if stat="$(cat "/proc/$pid/stat" 2> /dev/null)"; then
    stat="${stat##*) }"
    read -r -a fields <<< "$stat"
    total=$((fields[11] + fields[12]))
  fi
  for child in $(pgrep -P "$pid" 2> /dev/null || true); do
    total=$((total + $(cpu_ticks "$child")))
  done
  echo "$total"
}

CPU_START=()
CPU_END=()
snapshot_cpu() {  # array name
  local -n out="$1"
  local i
  out=()
  for i in "${!PIDS[@]}"; do out+=("$(cpu_ticks "${PIDS[$i]}")"); done
}

release_cpu_latency() {  # the PM QoS request ends with its holder
  if [[ -n "$LATENCY_PID" ]]; then
    kill -TERM "$LATENCY_PID" 2> /dev/null || true
    wait "$LATENCY_PID" 2> /dev/null || true
    LATENCY_PID=""
  fi
}

stop_graph() {
  ((STOPPED == 0)) || return 0
  STOPPED=1
  if [[ -n "$PROBE_PID" ]]; then
    kill -KILL "$PROBE_PID" 2> /dev/null || true
    wait "$PROBE_PID" 2> /dev/null || true
    PROBE_PID=""
  fi
  if [[ -n "$FAULTS_PID" ]]; then  # stopped first: no action may hit a stopping graph
    is_alive "$FAULTS_PID" && { log "stopping the fault plan before its end"; kill -INT "$FAULTS_PID" 2> /dev/null; }
    FAULTS_CODE=0
    wait "$FAULTS_PID" 2> /dev/null || FAULTS_CODE=$?
    FAULTS_PID=""
    ((FAULTS_CODE == 0)) || { log "ERROR: the fault plan failed (exit $FAULTS_CODE; log: $LOG_DIR/fault_plan.log)"; STATUS=1; }
  fi
  ((${#PIDS[@]})) || return 0
  local others=() i
  for i in "${!PIDS[@]}"; do [[ "$i" == "$RECORDER_INDEX" ]] || others+=("$i"); done
  log "stopping ${#others[@]} nodes (SIGINT), then the recorder"
  ((${#others[@]} == 0)) || signal_and_wait "$STOP_TIMEOUT_S" "${others[@]}"
  [[ -z "$RECORDER_INDEX" ]] || signal_and_wait "$RECORDER_STOP_TIMEOUT_S" "$RECORDER_INDEX"
  local bad=() planned=0
  for i in "${!PIDS[@]}"; do
    if planned_kill "$i"; then log "${NAMES[$i]} was killed by the fault plan (exit ${CODES[$i]}): expected"; planned=$((planned + 1)); continue; fi
    [[ "${CODES[$i]}" == 0 ]] || bad+=("${NAMES[$i]}=${CODES[$i]}")
  done
  release_cpu_latency
  if ((${#bad[@]})); then
    log "ERROR: nodes that did not exit with code 0: ${bad[*]} (logs in $LOG_DIR)"
    STATUS=1
  else
    log "all $((${#PIDS[@]} - planned)) nodes exited with code 0$( ((planned)) && echo " (and $planned killed by the fault plan)")"
  fi
}

# shellcheck disable=SC2317  # the trap handlers are invoked indirectly
on_signal() {
  if ((INTERRUPTED == 0)); then log "interrupted: stopping the graph cleanly (again to hurry it up)"; fi
  INTERRUPTED=$((INTERRUPTED + 1))
  if ((INTERRUPTED >= 3)); then STOP_TIMEOUT_S=1; RECORDER_STOP_TIMEOUT_S=3; fi
}
# shellcheck disable=SC2317
on_exit() {
  local rc=$?
  stop_graph
  release_cpu_latency  # also when no node was started
  exit "$rc"
}
trap on_signal INT TERM HUP
trap on_exit EXIT

json_str() {  # a JSON string literal
  local s="$1"
  s="${s//\\/\\\\}"; s="${s//\"/\\\"}"; s="${s//$'\t'/\\t}"; s="${s//$'\n'/\\n}"
  printf '"%s"' "$s"
}

write_run_json() {  # phase
  local i wall_s="$1"
  {
    echo "{"
    echo "  \"run_id\": $(json_str "$RUN_ID"),"
    echo "  \"run_dir\": $(json_str "$RUN_DIR"), \"bag\": $(json_str "$BAG"), \"plot\": $(json_str "$PLOT"), \"logs\": $(json_str "$LOG_DIR"),"
    echo "  \"scenario\": $(json_str "$SCENARIO"), \"controller\": $(json_str "$CONTROLLER"), \"plant\": $(json_str "$PLANT"),"
    echo "  \"amplitude_m\": $PLAN_AMPLITUDE_M, \"start_delay_s\": $PLAN_START_DELAY_S, \"duration_s\": $DURATION,"
    local actuators="" a
    for a in "${ACTUATORS[@]}"; do actuators+="${actuators:+, }$(json_str "$a")"; done
    echo "  \"seed\": ${SEED:-null}, \"actuators\": [$actuators],"
    echo "  \"ros_domain_id\": $ROS_DOMAIN_ID, \"launcher\": $(json_str "$LAUNCHER"), \"executor\": $(json_str "$PAM_EXECUTOR"), \"nice\": ${PAM_NODE_NICE:-null}, \"rt_priority\": ${RT_PRIORITY:-null}, \"cpu_latency_us\": ${CPU_LATENCY_US:-null}, \"chain_cpus\": $([[ -n "$CHAIN_CPUS" ]] && json_str "$CHAIN_CPUS" || echo null),"
    local params="" p
    for p in "${PARAMS[@]}"; do params+="${params:+, }$(json_str "$p")"; done
    echo "  \"defaults_file\": $(json_str "$PLAN_DEFAULTS_FILE"), \"extra_params\": [$params],"
    echo "  \"fault_plan\": $([[ -n "$FAULT_PLAN" ]] && json_str "$FAULT_PLAN" || echo null), \"fault_plan_exit_code\": ${FAULTS_CODE:-null},"
    echo "  \"startup_s\": ${STARTUP_S:-null}, \"interrupted\": $( ((INTERRUPTED)) && echo true || echo false),"
    echo "  \"cpu_wall_s\": ${wall_s:-null}, \"clock_ticks_per_s\": $CLK_TCK,"
    echo "  \"nodes\": ["
    for i in "${!PIDS[@]}"; do
      local code="${CODES[$i]:-null}" cpu="null"
      [[ "$code" =~ ^[0-9]+$ || "$code" == null ]] || code="$(json_str "$code")"
      if ((${#CPU_END[@]} > i && ${#CPU_START[@]} > i)); then cpu=$((CPU_END[i] - CPU_START[i])); fi
      printf '    {"name": %s, "pid": %s, "exit_code": %s, "cpu_ticks": %s}%s\n' "$(json_str "${NAMES[$i]}")" \
        "${PIDS[$i]}" "$code" "$cpu" "$( ((i + 1 < ${#PIDS[@]})) && echo ,)"
    done
    echo "  ]"
    echo "}"
  } > "$RUN_JSON"
}

now_s() { date +%s.%N; }

start_probe() {  # the probe's arguments: waits for the graph, then for the reference (run_graph.py)
  : > "$LOG_DIR/probe.out"
  # --linger: it stays in the graph until stop_graph (a participant leaving mid-run stalls every
  # node for 0.1-0.2 s: run_graph.py).
  setsid python -m pam_controller.tools.run_graph wait --linger --timeout "$STARTUP_TIMEOUT_S" "$@" \
    > "$LOG_DIR/probe.out" 2>> "$LOG_DIR/probe.log" < /dev/null &
  PROBE_PID=$!
}

wait_probe() {  # description, line prefix: wait until the probe prints the line, watching the nodes
  local what="$1" prefix="$2" rc=0
  while ! grep -q "^$prefix" "$LOG_DIR/probe.out"; do
    if ((INTERRUPTED)); then return 130; fi
    if find_dead_node; then
      log "ERROR: $DEAD stopped while waiting for $what; its last lines:"
      tail -n 15 "$(log_of "$DEAD_INDEX")" | sed 's/^/    /' >&2
      return 1
    fi
    if ! is_alive "$PROBE_PID"; then
      wait "$PROBE_PID" || rc=$?
      PROBE_PID=""
      grep -q "^$prefix" "$LOG_DIR/probe.out" && return 0
      cat "$LOG_DIR/probe.log" >&2 || true
      log "ERROR: the graph did not come up while waiting for $what (probe exit $rc; node logs in $LOG_DIR)"
      return 1
    fi
    sleep 0.1 || true
  done
}

fail_run() {  # status message
  local rc="$1"
  shift
  log "$*"
  stop_graph
  write_run_json ""
  exit "$rc"
}

# ---- start ----------------------------------------------------------------------------------
log "run dir $RUN_DIR (node logs in $LOG_DIR)"
log "ROS_DOMAIN_ID=$ROS_DOMAIN_ID, discovery LOCALHOST; look with: ROS_DOMAIN_ID=$ROS_DOMAIN_ID scripts/pam_topic list"
log "$SCENARIO on $PLANT with $CONTROLLER for $DURATION s, actuators: ${ACTUATORS[*]} ($LAUNCHER, $PAM_EXECUTOR executor, $([[ -n "$RT_PRIORITY" ]] && echo "SCHED_FIFO $RT_PRIORITY (executor threads)" || echo "normal priority"))"
T_START=$SECONDS
if [[ -n "$CPU_LATENCY_US" ]]; then
  python -m pam_graph.cpu_latency --max-latency-us "$CPU_LATENCY_US" 2>> "$LOG_DIR/cpu_latency.log" &
  LATENCY_PID=$!
  log "CPU wake-up latency held at $CPU_LATENCY_US us for the run (PAM_CPU_LATENCY; pam_graph/cpu_latency.py)"
fi

ns_list="$(join_by , "${NAMESPACES[@]}")"
start_node / pam_controller recorder_node recorder "${OVR_recorder[@]}" \
  -p "output_dir:=$(dirname "$BAG")" -p "bag_name:=$(basename "$BAG")" -p "namespaces:=[$(printf '"%s",' "${NAMESPACES[@]}" | sed 's/,$//')]"
RECORDER_INDEX=0
k=0
for ns in "${NAMESPACES[@]}"; do
  seed_args() { [[ -z "$SEED" ]] || echo "-p seed:=$((SEED * 100 + k * 10 + $1))"; }
  # shellcheck disable=SC2046
  start_node "$ns" pam_hw_sim plant_node plant "${OVR_plant[@]}"
  start_node "$ns" pam_hw_sim epv_node epv "${OVR_epv[@]}"
  # shellcheck disable=SC2046
  start_node "$ns" pam_hw_sim lvdt_node lvdt "${OVR_lvdt[@]}" $(seed_args 1)
  # shellcheck disable=SC2046
  start_node "$ns" pam_hw_sim pressure_sensor_node pressure_sensor "${OVR_pressure_sensor[@]}" $(seed_args 2)
  if ((PLAN_USES_OBSERVER)); then start_node "$ns" pam_controller observer_node observer "${OVR_observer[@]}"; fi
  # The supervisor before the controller: its latched safety/state is there when the law starts.
  start_node "$ns" pam_controller safety_node safety "${OVR_safety[@]}"
  start_node "$ns" pam_controller smc_node controller "${OVR_controller[@]}"
  k=$((k + 1))
done

probe_args=(--namespaces "$ns_list")
((PLAN_USES_OBSERVER)) && probe_args+=(--observer)
start_probe "${probe_args[@]}"
rc=0
wait_probe "the chains" graph || rc=$?
((rc == 0)) || fail_run "$([[ $rc == 130 ]] && echo 130 || echo 1)" "start-up aborted"
log "graph up after $((SECONDS - T_START)) s: starting the reference (scenario starts ${PLAN_START_DELAY_S} s later)"
for ns in "${NAMESPACES[@]}"; do
  start_node "$ns" pam_controller reference_node reference "${OVR_reference[@]}"
done
wait_probe "the reference" reference || rc=$?
((rc == 0)) || fail_run "$([[ $rc == 130 ]] && echo 130 || echo 1)" "start-up aborted"
read -r _ FIRST_REFERENCE_S RECORDING_REFERENCE_S < <(grep '^reference ' "$LOG_DIR/probe.out")
# The probe then arms every chain (safety/arm; the supervisors start disarmed, run_graph.py).
wait_probe "the arming" arm || rc=$?
((rc == 0)) || fail_run "$([[ $rc == 130 ]] && echo 130 || echo 1)" "start-up aborted: a chain could not be armed"
# The bag must hold the scenario's start: each reference node holds its clock at t = 0 until its
# controller and the recorder subscribe (wait_for_subscriber_nodes, run_graph.py), and logs the
# ROS time at which its clock starts. The run is timed from the latest of those starts.
SCENARIO_ORIGIN_S=""
for _ in $(seq 300); do
  SCENARIO_ORIGIN_S="$(for ns in "${NAMESPACES[@]}"; do
      sed -n 's/^\[INFO\] \[\([0-9.]*\)\] .*the clock runs.*/\1/p' \
        "$LOG_DIR/$(echo "${ns#/}/reference" | tr / .).log" 2> /dev/null | head -1 | grep . || echo missing
    done | awk 'BEGIN { m = 0 } $1 == "missing" { bad = 1 } $1 > m { m = $1 } END { if (!bad) printf "%.3f", m }')"
  [[ -n "$SCENARIO_ORIGIN_S" ]] && break
  ((INTERRUPTED == 0)) || break
  sleep 0.1 || true
done
[[ -n "$SCENARIO_ORIGIN_S" ]] || fail_run 1 "ERROR: a reference node's clock did not start within 30 s (its controller or the recorder never subscribed); see $LOG_DIR"
# The probe lingers in the graph (start_probe) until stop_graph stops it.
STARTUP_S=$((SECONDS - T_START))
# The reference node's t = 0 is at most one period before SCENARIO_ORIGIN_S.
END_S="$(awk -v r="$SCENARIO_ORIGIN_S" -v d="$PLAN_START_DELAY_S" -v D="$DURATION" 'BEGIN { printf "%.3f", r + d + D + 0.3 }')"
log "reference up after $STARTUP_S s; running until scenario time $DURATION s"
snapshot_cpu CPU_START
CPU_T0="$(now_s)"
write_run_json ""  # the pids, for whoever watches the run (completed at the end)
if [[ -n "$FAULT_PLAN" ]]; then  # its t_s = 0 is the scenario's start; the pids for kill from run.json
  # nice: its start-up (an interpreter importing rclpy) must not stall the chain it tests.
  setsid nice -n 10 python -m pam_controller.tools.fault_plan run "$FAULT_PLAN" --namespaces "$ns_list" \
    --origin-s "$(awk -v r="$SCENARIO_ORIGIN_S" -v d="$PLAN_START_DELAY_S" 'BEGIN { printf "%.3f", r + d }')" \
    --run-json "$RUN_JSON" > "$LOG_DIR/fault_plan.out" 2> "$LOG_DIR/fault_plan.log" < /dev/null &
  FAULTS_PID=$!
  log "fault plan $FAULT_PLAN started (log: $LOG_DIR/fault_plan.log)"
fi

# ---- run ------------------------------------------------------------------------------------
last_progress=$SECONDS
while awk -v now="$(now_s)" -v end="$END_S" 'BEGIN { exit !(now < end) }'; do
  ((INTERRUPTED == 0)) || break
  if find_dead_node; then
    if planned_kill "$DEAD_INDEX"; then log "$DEAD: killed by the fault plan (expected)"; continue; fi
    log "ERROR: $DEAD stopped during the run"
    STATUS=1
    break
  fi
  if ((SECONDS - last_progress >= 10)); then
    log "$(awk -v now="$(now_s)" -v end="$END_S" -v D="$DURATION" 'BEGIN { printf "scenario time %.0f of %s s", D - (end - 0.3 - now), D }')"
    last_progress=$SECONDS
  fi
  sleep 0.25 || true
done
snapshot_cpu CPU_END
CPU_WALL_S="$(awk -v a="$CPU_T0" -v b="$(now_s)" 'BEGIN { printf "%.3f", b - a }')"
# The metrics cover the scenario up to here (less than --duration after a Ctrl-C).
REPORT_DURATION="$(awk -v now="$(now_s)" -v end="$END_S" -v D="$DURATION" \
  'BEGIN { t = D - (end - 0.3 - now); if (t > D) t = D; printf "%.3f", t }')"

# ---- stop -----------------------------------------------------------------------------------
stop_graph
write_run_json "$CPU_WALL_S"
log "bag: $BAG"
# A recorder killed by the fault plan leaves its bag unclosed: repair it (everything flushed up to
# its last flush_period_s is kept, docs/SAFETY.md) so that the report can read it.
if [[ -n "$RECORDER_INDEX" ]] && planned_kill "$RECORDER_INDEX"; then
  log "the recorder was killed by the fault plan: repairing the bag"
  python -m pam_controller.tools.bag_repair "$BAG" >&2 || { log "ERROR: bag repair failed"; STATUS=1; }
fi

# ---- report ---------------------------------------------------------------------------------
report_args=("$BAG" --plot "$PLOT" --duration "$REPORT_DURATION" --run-info "$RUN_JSON" --write "$REPORT")
((JSON == 0)) || report_args+=(--json)
rc=0
if awk -v t="$REPORT_DURATION" 'BEGIN { exit !(t < 2) }'; then
  log "the scenario ran only $REPORT_DURATION s (< 2 s): no metrics"
  rc=-1
else
  python -m pam_controller.tools.run_report "${report_args[@]}" || rc=$?
fi
if ((rc == -1)); then
  :
elif ((rc != 0)); then
  log "ERROR: the report failed (exit $rc); the bag is $BAG"
  STATUS=1
else
  log "plot: $PLOT; report: $REPORT"
fi
if ((INTERRUPTED)); then exit 130; fi
exit "$STATUS"
