#!/usr/bin/env bash
# `fireflake wedge` against a real single-node Slurm: installs Debian's slurm-wlm and munge
# when missing, writes a configuration into a temporary folder, starts munged, slurmctld
# and slurmd (by PID; stopped on exit), submits a wedge of six runs as a job array with
# `--engine slurm --submit --wait`, runs the same wedge with `--engine local`, and checks
# that every run wrote the same files with the same bytes. run.json is compared without
# its wall-clock timings (`timings` and each frame's `times`), the only numbers in a run's
# folder that are not the simulation's. Run as root (CI is).
#
#   .ci/slurm-test.sh            builds target/debug/fireflake (the test profile) first
#   FIREFLAKE=path .ci/slurm-test.sh
set -euo pipefail
# A given binary's path, from where the script was started.
if [[ -n ${FIREFLAKE:-} ]]; then FIREFLAKE=$(readlink -f "$FIREFLAKE"); fi
cd "$(dirname "$0")/.."
ROOT=$PWD

if [[ $(id -u) != 0 ]]; then
  echo "slurm-test: must run as root (it starts munged, slurmctld and slurmd)" >&2
  exit 1
fi

# --- Slurm and munge --------------------------------------------------------------------
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v sbatch >/dev/null \
  || ! command -v munged >/dev/null; then
  echo "==> apt-get install slurm-wlm munge"
  export DEBIAN_FRONTEND=noninteractive
  if ! { apt-get update -q && apt-get install -y -q --no-install-recommends slurm-wlm munge; }; then
    echo "slurm-test: installing slurm-wlm and munge with apt-get failed" >&2
    exit 1
  fi
fi
for tool in slurmctld slurmd sbatch sinfo munged munge unmunge; do
  command -v "$tool" >/dev/null || { echo "slurm-test: $tool is missing after the install" >&2; exit 1; }
done

# --- the binary ---------------------------------------------------------------------------
if [[ -z ${FIREFLAKE:-} ]]; then
  echo "==> cargo build --profile test -p fireflake --bin fireflake"
  cargo build --profile test -p fireflake --bin fireflake
  FIREFLAKE=$ROOT/target/debug/fireflake
fi
[[ -x $FIREFLAKE ]] || { echo "slurm-test: no fireflake binary at $FIREFLAKE" >&2; exit 1; }

# --- a cluster of one node in a temporary folder ----------------------------------------
T=$(mktemp -d /tmp/fireflake-slurm.XXXXXX)
PIDS=()
cleanup() {
  status=$?
  for ((k = ${#PIDS[@]} - 1; k >= 0; k--)); do
    kill "${PIDS[k]}" 2>/dev/null || true
  done
  for pid in "${PIDS[@]}"; do
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$pid" 2>/dev/null || true
  done
  if [[ $status != 0 ]]; then
    echo "slurm-test: failed; the daemons' logs:" >&2
    for f in "$T"/*.log "$T"/munge/*.log "$T"/wedge-slurm/logs/*.log; do
      [[ -f $f ]] && { echo "--- $f" >&2; tail -n 30 "$f" >&2; }
    done
  fi
  rm -rf "$T"
  exit "$status"
}
trap cleanup EXIT

# munge: a key when there is none, the daemon in the foreground as the munge user.
if [[ ! -s /etc/munge/munge.key ]]; then
  mkdir -p /etc/munge
  if command -v mungekey >/dev/null; then
    mungekey --create --keyfile=/etc/munge/munge.key
  else
    dd if=/dev/urandom of=/etc/munge/munge.key bs=1 count=1024 status=none
  fi
fi
chown munge:munge /etc/munge /etc/munge/munge.key
chmod 0700 /etc/munge
chmod 0400 /etc/munge/munge.key
mkdir -p /run/munge /var/lib/munge /var/log/munge
chown munge:munge /run/munge /var/lib/munge /var/log/munge
chmod 0755 /run/munge
# The daemon's files in a folder of its own (munged insists on a searchable path).
chmod 0755 "$T"
mkdir -p "$T/munge"
chown munge:munge "$T/munge"
SOCKET=$T/munge/munge.socket
runuser -u munge -- munged --foreground --socket="$SOCKET" --pid-file="$T/munge/munged.pid" \
  --log-file="$T/munge/munged.log" --seed-file="$T/munge/munged.seed" >"$T/munged.out" 2>&1 &
PIDS+=($!)
for _ in $(seq 50); do [[ -S $SOCKET && -s $T/munge/munged.pid ]] && break; sleep 0.1; done
# runuser passes a signal on to munged; its own PID is stopped too, should it not.
[[ -s $T/munge/munged.pid ]] && PIDS+=("$(cat "$T/munge/munged.pid")")
munge --socket="$SOCKET" -n | unmunge --socket="$SOCKET" >/dev/null \
  || { echo "slurm-test: munge does not work" >&2; exit 1; }

CPUS=$(nproc)
mkdir -p "$T/state" "$T/spool"
CONF=$T/slurm.conf
cat >"$CONF" <<EOF
ClusterName=fireflake-ci
SlurmctldHost=localhost
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$SOCKET
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SlurmdParameters=config_overrides
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/slurmctld.log
SlurmdLogFile=$T/slurmd.log
SlurmctldPort=16817
SlurmdPort=16818
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
JobAcctGatherType=jobacct_gather/none
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=1000 State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF=$CONF

slurmctld -D -i -f "$CONF" >"$T/slurmctld.out" 2>&1 &
PIDS+=($!)
slurmd -D -f "$CONF" -N localhost >"$T/slurmd.out" 2>&1 &
PIDS+=($!)
echo "==> waiting for the node"
for k in $(seq 100); do
  state=$(sinfo -h -N -o %T 2>/dev/null || true)
  [[ $state == idle ]] && break
  [[ $k == 100 ]] && { echo "slurm-test: the node is not idle after 20 s (sinfo: '$state')" >&2; exit 1; }
  sleep 0.2
done
sinfo

# --- the same wedge under Slurm and on this machine ---------------------------------------
SPEC=$T/wedge.toml
cat >"$SPEC" <<'EOF'
version = 1
scene = "rising-flame"
frames = 20
size = 64
threads = 1
export = ["particles"]
seeds = [1, 2]

[axes]
"chaos.phi" = [0.0, 0.25, 0.5]

[slurm]
partition = "debug"
mem = "200M"
time = "00:05:00"
EOF

echo "==> fireflake wedge --engine slurm --submit --wait"
start=$(date +%s)
"$FIREFLAKE" wedge "$SPEC" --out "$T/wedge-slurm" --engine slurm --submit --wait --jobs 2
echo "    (slurm: $(($(date +%s) - start)) s)"
grep -q -- '--array=0-5%2' "$T/wedge-slurm/wedge.sbatch"
ls "$T"/wedge-slurm/logs/slurm-*_5.log >/dev/null

echo "==> fireflake wedge --engine local"
start=$(date +%s)
"$FIREFLAKE" wedge "$SPEC" --out "$T/wedge-local" --jobs 2
echo "    (local: $(($(date +%s) - start)) s)"

echo "==> the runs' files, Slurm against local"
strip() { jq -S 'del(.timings) | .frames |= map(del(.times))' "$1"; }
runs=0
for d in "$T"/wedge-slurm/runs/*/; do
  n=$(basename "$d")
  l=$T/wedge-local/runs/$n
  [[ -d $l ]] || { echo "slurm-test: run $n is missing from the local wedge" >&2; exit 1; }
  diff <(cd "$d" && find . -type f | sort) <(cd "$l" && find . -type f | sort) \
    || { echo "slurm-test: run $n: not the same files" >&2; exit 1; }
  [[ $(jq -r .completed "$d/run.json") == true ]] || { echo "slurm-test: run $n did not complete" >&2; exit 1; }
  files=0
  while IFS= read -r f; do
    if [[ $f == ./run.json ]]; then
      cmp <(strip "$d/$f") <(strip "$l/$f") || { echo "slurm-test: run $n: run.json differs" >&2; exit 1; }
    else
      cmp "$d/$f" "$l/$f" || { echo "slurm-test: run $n: $f differs" >&2; exit 1; }
    fi
    files=$((files + 1))
  done < <(cd "$d" && find . -type f | sort)
  runs=$((runs + 1))
  echo "    run $n: $files files the same"
done
[[ $runs == 6 ]] || { echo "slurm-test: $runs runs, not 6" >&2; exit 1; }
for f in wedge.csv wedge.md wedge.json contact.png; do
  [[ -s $T/wedge-slurm/$f ]] || { echo "slurm-test: collect wrote no $f" >&2; exit 1; }
done
ls "$T"/wedge-slurm/plots/cool_spread-vs-chaos-phi.png >/dev/null
[[ $(grep -c ',done,' "$T/wedge-slurm/wedge.csv") == 6 ]]
# The tables agree too, but for the wall times (wedge.csv's sixth column).
cmp <(cut -d, -f1-5,7- "$T/wedge-slurm/wedge.csv") <(cut -d, -f1-5,7- "$T/wedge-local/wedge.csv") \
  || { echo "slurm-test: wedge.csv differs beyond the wall times" >&2; exit 1; }

# A task that fails is named: something in the way of run 4's frames makes that run
# refuse its folder (exit 4); the array ends, and the wedge exits 6 naming run 0004.
echo "==> a failed task is named (exit 6)"
mkdir -p "$T/wedge-bad/runs/0004"
echo mine >"$T/wedge-bad/runs/0004/frames"
set +e
"$FIREFLAKE" wedge "$SPEC" --out "$T/wedge-bad" --engine slurm --submit --wait 2>"$T/bad.err"
code=$?
set -e
if [[ $code != 6 ]] || ! grep -q 'run 0004: missing' "$T/bad.err"; then
  echo "slurm-test: expected exit 6 naming run 0004, got $code: $(cat "$T/bad.err")" >&2
  exit 1
fi
grep -q 'in the way' "$T"/wedge-bad/logs/slurm-*_4.log
[[ $(grep -c ',done,' "$T/wedge-bad/wedge.csv") == 5 ]]
echo "==> slurm-test passed: $runs runs, the same bytes under Slurm and locally"
