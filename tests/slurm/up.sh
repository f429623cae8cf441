#!/usr/bin/env bash
# Start a single-node Slurm cluster on this machine (Debian 12, run as root, no systemd needed).
#
# Idempotent: installs packages only if missing, rewrites /etc/slurm/slurm.conf only when its
# content changes (restarting the daemons then), starts munged / slurmctld / slurmd only if they
# are not running, resumes the node if a previous run left it DOWN or DRAINED, and waits until the
# node is usable. Last line printed on success:
#   slurm: up (node NAME, N cpus, partition PART)
#
# Knobs (environment): SLURM_PARTITION (default debug), SLURM_UP_TIMEOUT (seconds, default 60).
# Jobs may run as root. Accounting is off: use squeue / scontrol show job, not sacct.
# Finished jobs stay visible to `scontrol show job` for MinJobAge (3600 s).
# Stop with tests/slurm/down.sh.
set -euo pipefail
export PATH="$PATH:/usr/local/sbin:/usr/sbin:/sbin"

PARTITION="${SLURM_PARTITION:-debug}"
TIMEOUT="${SLURM_UP_TIMEOUT:-60}"
CLUSTER=sdkre
MARKER="# Managed by sdkre tests/slurm/up.sh -- rewritten on every run; local edits are lost."
CONF=/etc/slurm/slurm.conf
STATE=/var/lib/slurm/slurmctld
SPOOL=/var/lib/slurm/slurmd
LOGDIR=/var/log/slurm
RUNDIR=/run/slurm
CTLD_LOG=$LOGDIR/slurmctld.log
SLURMD_LOG=$LOGDIR/slurmd.log
MUNGE_LOG=/var/log/munge/munged.log
START=$(date +%s)

say() { echo "slurm: $*"; }
elapsed() { echo $(($(date +%s) - START)); }

die() {
    echo "slurm: ERROR: $*" >&2
    for f in "$MUNGE_LOG" "$CTLD_LOG" "$SLURMD_LOG"; do
        if [ -f "$f" ]; then
            echo "---- tail -n 20 $f" >&2
            tail -n 20 "$f" >&2 || true
        fi
    done
    exit 1
}

[ "$(id -u)" -eq 0 ] || die "must run as root"

# PIDs of live processes named exactly $1. Zombies are skipped: PID 1 on these machines reaps
# orphans only now and then, so a daemon that just died can linger as <defunct> and plain
# `pgrep -x` would still report it as running.
live_pids() {
    local p
    for p in $(pgrep -x "$1"); do
        [ "$(ps -o stat= -p "$p" 2>/dev/null | cut -c1)" = Z ] || [ ! -e "/proc/$p" ] || echo "$p"
    done
}
running() { [ -n "$(live_pids "$1")" ]; }
# Dies unless $1 is running. While a daemon forks itself into the background there is a short
# window where pgrep sees only the exiting parent (a zombie a moment later), so look 3 times.
alive_or_die() {
    local i
    for i in 1 2 3; do
        running "$1" && return 0
        sleep 0.3
    done
    die "$1 exited (see its log below)"
}

# ---------------------------------------------------------------- packages
missing=()
command -v slurmctld >/dev/null 2>&1 || missing+=(slurmctld)
command -v slurmd >/dev/null 2>&1 || missing+=(slurmd)
command -v sbatch >/dev/null 2>&1 || missing+=(slurm-client)
command -v munged >/dev/null 2>&1 || missing+=(munge)
if [ ${#missing[@]} -gt 0 ]; then
    say "installing ${missing[*]}"
    t0=$(date +%s)
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >/dev/null || die "apt-get update failed"
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null ||
        die "apt-get install ${missing[*]} failed"
    say "installed in $(($(date +%s) - t0))s"
fi

# ---------------------------------------------------------------- munge
mkdir -p /etc/munge /run/munge /var/lib/munge /var/log/munge
chown munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge
chmod 0700 /etc/munge /var/lib/munge /var/log/munge
chmod 0755 /run/munge
if [ ! -s /etc/munge/munge.key ]; then
    say "creating munge key"
    if command -v mungekey >/dev/null 2>&1; then
        rm -f /etc/munge/munge.key
        mungekey --create --keyfile=/etc/munge/munge.key
    else
        dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
    fi
fi
chown munge:munge /etc/munge/munge.key
chmod 0400 /etc/munge/munge.key

if ! running munged; then
    say "starting munged"
    # --force: start even if a previous munged left a stale socket / pid file behind.
    runuser -u munge -- /usr/sbin/munged --force || die "munged failed to start"
fi
for _ in $(seq 1 50); do
    munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break
    sleep 0.1
done
munge -n 2>/dev/null | unmunge >/dev/null 2>&1 || die "munge does not work (munge -n | unmunge)"

# ---------------------------------------------------------------- slurm.conf
NODE=$(hostname -s)
# `slurmd -C` prints the real topology (Sockets/Cores/Threads, RealMemory); giving only CPUs=N
# makes slurmd register with a socket mismatch and the node goes INVALID/DOWN.
NODELINE=$(slurmd -C 2>/dev/null | grep -m1 '^NodeName=') || die "slurmd -C printed no NodeName line"
[ "${NODELINE%% *}" = "NodeName=$NODE" ] || die "slurmd -C reports '${NODELINE%% *}', hostname -s is '$NODE'"

mkdir -p /etc/slurm "$STATE" "$SPOOL" "$LOGDIR" "$RUNDIR"
chmod 0755 "$STATE" "$SPOOL" "$LOGDIR" "$RUNDIR"

NEWCONF=$(mktemp)
trap 'rm -f "$NEWCONF"' EXIT
cat >"$NEWCONF" <<EOF
$MARKER
ClusterName=$CLUSTER
SlurmctldHost=$NODE(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
MailProg=/bin/true
SwitchType=switch/none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
# Default batch_sched_delay=3 starts a batch job up to 3 s after sbatch; 0 makes it ~immediate.
SchedulerParameters=batch_sched_delay=0
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
# Reject at submit time jobs that can never run here (e.g. -c 8 on a 2-cpu node) instead of
# leaving them PENDING (Reason=PartitionConfig) forever.
EnforcePartLimits=ALL
# Keep finished jobs in slurmctld's memory for an hour so "scontrol show job" still shows them.
MinJobAge=3600
# Seconds between SIGTERM and SIGKILL on cancel / time limit (default 30).
KillWait=5
OverTimeLimit=0
SlurmctldPort=6817
SlurmdPort=6818
StateSaveLocation=$STATE
SlurmdSpoolDir=$SPOOL
SlurmctldPidFile=$RUNDIR/slurmctld.pid
SlurmdPidFile=$RUNDIR/slurmd.pid
SlurmctldLogFile=$CTLD_LOG
SlurmdLogFile=$SLURMD_LOG
SlurmctldDebug=info
SlurmdDebug=info
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
$NODELINE NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=$PARTITION Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF

conf_changed=0
if [ ! -f "$CONF" ] || ! cmp -s "$NEWCONF" "$CONF"; then
    conf_changed=1
    if [ -f "$CONF" ] && ! grep -qxF "$MARKER" "$CONF"; then
        cp -p "$CONF" "$CONF.bak.$(date +%Y%m%d%H%M%S)"
        say "backed up foreign $CONF"
    fi
    install -m 0644 "$NEWCONF" "$CONF"
    say "wrote $CONF"
fi

stop_daemon() { # name: TERM, wait up to 15 s, then KILL
    local name=$1 pids
    pids=$(live_pids "$name")
    [ -n "$pids" ] || return 0
    say "stopping $name (config changed)"
    kill -TERM $pids 2>/dev/null || true
    for _ in $(seq 1 150); do
        running "$name" || return 0
        sleep 0.1
    done
    pids=$(live_pids "$name")
    [ -z "$pids" ] || kill -KILL $pids 2>/dev/null || true
    sleep 0.2
}
if [ "$conf_changed" = 1 ]; then
    stop_daemon slurmd
    stop_daemon slurmctld
fi

# slurmctld exits (silently unless you read its log) when StateSaveLocation/clustername names a
# different cluster than ClusterName: drop the stale file.
if [ -f "$STATE/clustername" ] && [ "$(cat "$STATE/clustername")" != "$CLUSTER" ]; then
    say "removing stale $STATE/clustername ($(cat "$STATE/clustername"))"
    rm -f "$STATE/clustername"
fi

# ---------------------------------------------------------------- daemons
if ! running slurmctld; then
    say "starting slurmctld"
    rm -f "$RUNDIR/slurmctld.pid"
    slurmctld || die "slurmctld failed to start"
fi
deadline=$(($(date +%s) + TIMEOUT)) # for slurmctld to answer and then for the node to be idle
until scontrol ping 2>/dev/null | grep -q 'is UP'; do
    alive_or_die slurmctld
    [ "$(date +%s)" -lt "$deadline" ] || die "slurmctld did not answer 'scontrol ping' within ${TIMEOUT}s"
    sleep 0.5
done

if ! running slurmd; then
    say "starting slurmd"
    rm -f "$RUNDIR/slurmd.pid"
    slurmd || die "slurmd failed to start"
fi

# ---------------------------------------------------------------- wait for the node
state=""
resumed=0
while :; do
    alive_or_die slurmctld
    alive_or_die slurmd
    # %T: long state, e.g. idle, mixed, allocated, down*, drained, unknown* ('*' = not responding)
    state=$(sinfo -h -n "$NODE" -p "$PARTITION" -o '%T' 2>/dev/null | head -n1 || true)
    case "$state" in
    idle | mixed | allocated | completing) break ;;
    down | drain | drained | draining | fail | failing | "inval" | "invalid")
        # Responding but administratively down (e.g. left by a previous run): resume once.
        if [ "$resumed" = 0 ]; then
            reason=$(sinfo -h -n "$NODE" -o '%E' 2>/dev/null || true)
            say "node $NODE is $state (${reason:-no reason}); resuming"
            scontrol update nodename="$NODE" state=resume || true
            resumed=1
        fi
        ;;
    esac
    if [ "$(date +%s)" -ge "$deadline" ]; then
        sinfo -N -l >&2 || true
        scontrol show node "$NODE" >&2 || true
        die "node $NODE not idle after ${TIMEOUT}s (state '${state:-none}')"
    fi
    sleep 0.5
done

CPUS=$(sinfo -h -n "$NODE" -o '%c' | head -n1)
say "ready after $(elapsed)s"
echo "slurm: up (node $NODE, $CPUS cpus, partition $PARTITION)"
