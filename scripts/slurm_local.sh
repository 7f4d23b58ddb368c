#!/usr/bin/env bash
# A one-node SLURM cluster on this machine (munged + slurmctld + slurmd), for testing sweeps, job
# arrays, timeouts and requeues without a real cluster.
#
#   bash scripts/slurm_local.sh [start] [DIR]   # install if missing, configure, start; wait for an idle node
#   bash scripts/slurm_local.sh stop [DIR]      # stop slurmd and slurmctld started from DIR
#   bash scripts/slurm_local.sh status [DIR]    # sinfo of the local cluster
#
# DIR (default /tmp/r900ssl-slurm, or $R900_SLURM_DIR) holds slurm.conf, state, spool, pid and log files.
# Clients need SLURM_CONF=DIR/slurm.conf; when /etc/slurm/slurm.conf does not exist it is linked there,
# so plain `sinfo` / `sbatch` work too. Starting again while the cluster answers is a no-op.
# Debian packages slurmctld slurmd slurm-client munge are installed with apt-get when missing (root only).
set -euo pipefail

cmd=${1:-start}
case "$cmd" in start | stop | status) shift || true ;; *) cmd=start ;; esac
DIR=${1:-${R900_SLURM_DIR:-/tmp/r900ssl-slurm}}
CONF=$DIR/slurm.conf
export SLURM_CONF=$CONF

say() { echo "slurm_local: $*" >&2; }
die() { say "$*"; exit 1; }

install_packages() {
    local missing=()
    for bin in slurmctld slurmd sinfo munged; do
        command -v "$bin" >/dev/null 2>&1 || PATH=$PATH:/usr/sbin command -v "$bin" >/dev/null 2>&1 || missing+=("$bin")
    done
    [ ${#missing[@]} -eq 0 ] && return 0
    [ "$(id -u)" -eq 0 ] || die "missing ${missing[*]} and not root: install slurmctld slurmd slurm-client munge"
    command -v apt-get >/dev/null 2>&1 || die "missing ${missing[*]} and no apt-get: install SLURM and munge"
    say "installing slurmctld slurmd slurm-client munge (apt-get)"
    export DEBIAN_FRONTEND=noninteractive
    apt-get -o DPkg::Lock::Timeout=300 update -qq >/dev/null
    apt-get -o DPkg::Lock::Timeout=300 install -y -qq slurmctld slurmd slurm-client munge >/dev/null
}

cluster_up() {
    # the controller answers and the node is idle or busy (not down/drained/unknown)
    scontrol ping 2>/dev/null | grep -q "is UP" || return 1
    sinfo -h -N -o "%T" 2>/dev/null | grep -qE "^(idle|mixed|allocated|completing)" || return 1
}

start_munge() {
    if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then return 0; fi
    if [ ! -s /etc/munge/munge.key ]; then
        mkdir -p /etc/munge
        dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
    fi
    chown -R munge:munge /etc/munge && chmod 700 /etc/munge && chmod 400 /etc/munge/munge.key
    mkdir -p /run/munge /var/lib/munge /var/log/munge
    chown munge:munge /run/munge /var/lib/munge /var/log/munge
    runuser -u munge -- /usr/sbin/munged
    for _ in $(seq 50); do
        munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && return 0
        sleep 0.1
    done
    die "munged did not start"
}

write_conf() {  # write_conf FILE
    local out=$1 host cpus mem
    host=$(hostname -s)
    cpus=$(env -u OMP_NUM_THREADS -u OMP_THREAD_LIMIT nproc)  # nproc alone honours OMP_NUM_THREADS
    # RealMemory in MB, a little under the total so that slurmd's own check never drains the node
    mem=$(free -m | awk '/^Mem:/ {print int($2 * 0.9)}')
    mkdir -p "$DIR/state" "$DIR/spool" "$DIR/log"
    cat >"$out" <<EOF
# One-node cluster written by scripts/slurm_local.sh
ClusterName=r900local
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
# a requeued job waits cred_expire seconds before it starts again (default 120)
AuthInfo=cred_expire=10
CredType=cred/munge
StateSaveLocation=$DIR/state
SlurmdSpoolDir=$DIR/spool
SlurmctldPidFile=$DIR/slurmctld.pid
SlurmdPidFile=$DIR/slurmd.pid
SlurmctldLogFile=$DIR/log/slurmctld.log
SlurmdLogFile=$DIR/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
ReturnToService=2
SlurmctldTimeout=30
SlurmdTimeout=60
InactiveLimit=0
MinJobAge=300
KillWait=10
Waittime=0
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
EOF
}

link_conf() {
    if [ ! -e /etc/slurm/slurm.conf ] || [ -L /etc/slurm/slurm.conf ]; then
        mkdir -p /etc/slurm && ln -sfn "$CONF" /etc/slurm/slurm.conf 2>/dev/null || true
    fi
}

stop_daemons() {
    local name pidfile pid
    for name in slurmd slurmctld; do
        pidfile=$DIR/$name.pid
        pid=$(cat "$pidfile" 2>/dev/null || true)
        if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then
            kill "$pid"
            for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
            say "stopped $name"
        fi
        rm -f "$pidfile"
    done
}

case "$cmd" in
stop)
    stop_daemons
    exit 0
    ;;
status)
    sinfo
    exit 0
    ;;
esac

install_packages
export PATH=$PATH:/usr/sbin
mkdir -p "$DIR"
write_conf "$DIR/slurm.conf.new"
if [ -f "$CONF" ] && cmp -s "$CONF" "$DIR/slurm.conf.new" && cluster_up; then
    rm -f "$DIR/slurm.conf.new"
    say "already running ($CONF)"
    sinfo >&2
    exit 0
fi
[ "$(id -u)" -eq 0 ] || die "starting the daemons needs root (munged, slurmd)"
start_munge
stop_daemons
mv "$DIR/slurm.conf.new" "$CONF"
link_conf
slurmctld -f "$CONF"
slurmd -f "$CONF"
for _ in $(seq 300); do
    if cluster_up; then
        say "node $(hostname -s) idle in partition debug ($(env -u OMP_NUM_THREADS nproc) CPUs); SLURM_CONF=$CONF"
        exit 0
    fi
    # a node left down by an earlier, unclean stop comes back with an explicit resume
    if sinfo -h -N -o "%T" 2>/dev/null | grep -qE "^down"; then
        scontrol update NodeName="$(hostname -s)" State=RESUME 2>/dev/null || true
    fi
    sleep 0.2
done
tail -n 20 "$DIR/log/slurmctld.log" "$DIR/log/slurmd.log" >&2 || true
die "the node did not become idle within 60 s (logs in $DIR/log)"
