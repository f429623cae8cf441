#!/usr/bin/env bash
# Stop the single-node Slurm cluster started by tests/slurm/up.sh (for local use).
# Stops slurmd, slurmctld and (unless KEEP_MUNGE=1) munged. Job state in
# /var/lib/slurm/slurmctld is kept; pass --purge to delete state, spool and logs as well.
set -euo pipefail
export PATH="$PATH:/usr/local/sbin:/usr/sbin:/sbin"

# PIDs of live (non-zombie) processes named exactly $1; see up.sh.
live_pids() {
    local p
    for p in $(pgrep -x "$1"); do
        [ "$(ps -o stat= -p "$p" 2>/dev/null | cut -c1)" = Z ] || [ ! -e "/proc/$p" ] || echo "$p"
    done
}

stop() { # name: TERM, wait up to 15 s, then KILL
    local name=$1 pids
    pids=$(live_pids "$name")
    [ -n "$pids" ] || return 0
    echo "slurm: stopping $name ("$pids")"
    kill -TERM $pids 2>/dev/null || true
    for _ in $(seq 1 150); do
        [ -n "$(live_pids "$name")" ] || return 0
        sleep 0.1
    done
    echo "slurm: $name still running after 15s, sending KILL"
    pids=$(live_pids "$name")
    [ -z "$pids" ] || kill -KILL $pids 2>/dev/null || true
}

stop slurmd
stop slurmctld
[ "${KEEP_MUNGE:-0}" = 1 ] || stop munged

if [ "${1:-}" = "--purge" ]; then
    rm -rf /var/lib/slurm/slurmctld /var/lib/slurm/slurmd /var/log/slurm/slurmctld.log \
        /var/log/slurm/slurmd.log
    echo "slurm: purged state, spool and logs"
fi
echo "slurm: down"
