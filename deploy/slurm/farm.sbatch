#!/bin/bash
# A farm on a Slurm allocation: the master on the first node, one slave per other node.
#
#   sbatch --nodes=9 deploy/slurm/farm.sbatch scenes/orbit.rhai out/orbit
#
#SBATCH --job-name=brewster
#SBATCH --nodes=5
#SBATCH --ntasks-per-node=1
#SBATCH --exclusive
#SBATCH --time=04:00:00
set -euo pipefail
SCENE=${1:-scenes/orbit.rhai}
OUT=${2:-out/brewster-$SLURM_JOB_ID}
BREWSTER=${BREWSTER:-brewster}
PORT=7878
MASTER=$(scontrol show hostnames "$SLURM_JOB_NODELIST" | head -n 1)
SLAVES=$((SLURM_JOB_NUM_NODES - 1))

# A token and a certificate for this job only, readable by the job's owner.
SECRETS=$(mktemp -d "$HOME/.brewster-$SLURM_JOB_ID.XXXX")
trap 'rm -rf "$SECRETS"' EXIT
umask 077
head -c 32 /dev/urandom | base64 > "$SECRETS/token"
"$BREWSTER" tls-cert --out-dir "$SECRETS" --name "$MASTER"

srun --nodes=1 --ntasks=1 --nodelist="$MASTER" "$BREWSTER" master --listen 0.0.0.0:$PORT --token-file "$SECRETS/token" --tls-cert "$SECRETS/cert.pem" --tls-key "$SECRETS/key.pem" --min-slaves "$SLAVES" "$SCENE" --out-dir "$OUT" --stats-json "$OUT/stats.json" &
MASTER_PID=$!

srun --nodes="$SLAVES" --ntasks="$SLAVES" --exclude="$MASTER" "$BREWSTER" slave --connect "$MASTER:$PORT" --token-file "$SECRETS/token" --tls-ca "$SECRETS/cert.pem" --max-attempts 30 &

# The master ends the job: it tells the slaves to exit when every frame is written.
wait "$MASTER_PID"
wait
