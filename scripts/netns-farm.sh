#!/usr/bin/env bash
# The farm over a real (emulated) network: the master and each slave in a network
# namespace of its own, joined by veth pairs with `tc netem` (5 ms delay, 100 Mbit/s each
# way), TLS and a token as off-loopback use requires. Renders the same animation there
# and on plain loopback, and reports frame times and bytes shipped for both. Cleans up
# the namespaces it made, even on failure. Needs root (ip netns).
#
#   sudo scripts/netns-farm.sh [SLAVES] [FRAMES]      # defaults: 2 slaves, 12 frames
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-2}
FRAMES=${2:-12}
LAST=$((FRAMES - 1))
cargo build --release -q -p brewster-cli
B=$(pwd)/target/release/brewster
T=$(mktemp -d)
PIDS=()
NS=(bw-master)
for i in $(seq 1 "$N"); do NS+=("bw-slave$i"); done

cleanup() {
  for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  for ns in "${NS[@]}"; do ip netns del "$ns" 2>/dev/null || true; done
  rm -rf "$T"
}
trap cleanup EXIT

for ns in "${NS[@]}"; do
  ip netns del "$ns" 2>/dev/null || true
  ip netns add "$ns"
  ip -n "$ns" link set lo up
done
# netem needs the kernel's sch_netem; without it each slave reaches the master through
# scripts/shape-proxy.py in its own namespace (the same delay and rate, in user space).
SHAPE=netem
if ! ip netns exec bw-master tc qdisc add dev lo root netem delay 1ms 2>/dev/null; then
  SHAPE=proxy
  echo "note: this kernel has no sch_netem; shaping with scripts/shape-proxy.py" >&2
else
  ip netns exec bw-master tc qdisc del dev lo root
fi
NAMES=()
for i in $(seq 1 "$N"); do
  ip link add "bwm$i" type veth peer name "bws$i"
  ip link set "bwm$i" netns bw-master
  ip link set "bws$i" netns "bw-slave$i"
  ip -n bw-master addr add "10.77.$i.1/24" dev "bwm$i"
  ip -n "bw-slave$i" addr add "10.77.$i.2/24" dev "bws$i"
  ip -n bw-master link set "bwm$i" up
  ip -n "bw-slave$i" link set "bws$i" up
  # 5 ms and 100 Mbit/s in each direction.
  if [ "$SHAPE" = netem ]; then
    ip netns exec bw-master tc qdisc add dev "bwm$i" root netem delay 5ms rate 100mbit
    ip netns exec "bw-slave$i" tc qdisc add dev "bws$i" root netem delay 5ms rate 100mbit
  fi
  NAMES+=(--name "10.77.$i.1")
done
NAMES+=(--name 127.0.0.1)

head -c 32 /dev/urandom | base64 > "$T/token"
chmod 600 "$T/token"
"$B" tls-cert --out-dir "$T/tls" "${NAMES[@]}" >/dev/null
ARGS=(scenes/orbit.rhai --frames "0..$LAST" --width 320 --height 320 --min-slaves "$N")

# Over the emulated network.
ip netns exec bw-master "$B" master --listen 0.0.0.0:7878 --token-file "$T/token" \
  --tls-cert "$T/tls/cert.pem" --tls-key "$T/tls/key.pem" "${ARGS[@]}" \
  --out-dir "$T/net" --stats-json "$T/net.json" 2>"$T/master.log" &
MASTER=$!
PIDS+=("$MASTER")
for i in $(seq 1 "$N"); do
  TARGET="10.77.$i.1:7878"
  if [ "$SHAPE" = proxy ]; then
    mkfifo "$T/ready$i"
    ip netns exec "bw-slave$i" python3 scripts/shape-proxy.py 127.0.0.1:7878 "$TARGET" 5 100 >"$T/ready$i" &
    PIDS+=($!)
    read -r _ <"$T/ready$i"   # the proxy is listening
    TARGET=127.0.0.1:7878
  fi
  ip netns exec "bw-slave$i" "$B" slave --connect "$TARGET" --token-file "$T/token" \
    --tls-ca "$T/tls/cert.pem" --threads 1 --max-attempts 50 2>>"$T/slaves.log" &
  PIDS+=($!)
done
S=$(date +%s.%N)
wait "$MASTER" || { cat "$T/master.log"; exit 1; }
E=$(date +%s.%N)
NET=$(python3 -c "print($E - $S)")

# The same on loopback.
S=$(date +%s.%N)
"$B" cluster --slaves "$N" --slave-threads 1 "${ARGS[@]}" --out-dir "$T/lo" --stats-json "$T/lo.json" 2>/dev/null
E=$(date +%s.%N)
LO=$(python3 -c "print($E - $S)")

for f in "$T"/lo/*.png; do cmp -s "$f" "$T/net/$(basename "$f")" || { echo "images differ: $f"; exit 1; }; done

python3 - "$T" "$NET" "$LO" "$N" "$SHAPE" <<'PY'
import json, sys, os
T, net, lo, n, shape = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
def load(f):
    return json.load(open(os.path.join(T, f)))["farm"]
a, b = load("net.json"), load("lo.json")
links = {"netem": "5 ms + 100 Mbit/s per link (tc netem)",
         "proxy": "5 ms + 100 Mbit/s per link (user-space shaping proxy: this kernel has no sch_netem)"}[shape]
print(f"## {n} slaves in network namespaces, {links}, TLS, against loopback\n")
print("| frame | netns frame time (s) | loopback frame time (s) |")
print("|---|---:|---:|")
fa = [f for f in a["fields"] if not f["calibration"]]
fb = [f for f in b["fields"] if not f["calibration"]]
for x, y in zip(fa, fb):
    print(f"| {x['name']} | {x['wall_s']:.3f} | {y['wall_s']:.3f} |")
def total(d, k):
    return sum(s[k] for s in d["slaves"])
print()
print("| | netns | loopback |")
print("|---|---:|---:|")
print(f"| whole run (s) | {net:.2f} | {lo:.2f} |")
print(f"| mean frame time after frame 0 (s) | {sum(f['wall_s'] for f in fa[1:])/max(len(fa)-1,1):.3f} | {sum(f['wall_s'] for f in fb[1:])/max(len(fb)-1,1):.3f} |")
print(f"| bytes sent to slaves | {total(a,'bytes_received')/1e6:.2f} MB | {total(b,'bytes_received')/1e6:.2f} MB |")
print(f"| of which voxels | {total(a,'volume_bytes')/1e6:.2f} MB | {total(b,'volume_bytes')/1e6:.2f} MB |")
print(f"| of which shadow-map tiles | {total(a,'shadow_bytes')/1e6:.2f} MB | {total(b,'shadow_bytes')/1e6:.2f} MB |")
# Ideal: each batch's work at the slaves' summed measured speed (`ideal_s` per field);
# against the whole run, start-up, handshakes, shipping and calibration included.
ideal = lambda d: sum(f["ideal_s"] for f in d["fields"] if not f["calibration"])
print(f"| ideal (work ÷ summed slave speed, s) | {ideal(a):.2f} | {ideal(b):.2f} |")
print(f"| throughput ÷ ideal | {ideal(a)/net:.2f} | {ideal(b)/lo:.2f} |")
print("\nImages identical on both: yes.")
PY
