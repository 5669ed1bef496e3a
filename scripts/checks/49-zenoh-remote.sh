#!/usr/bin/env bash
# The axis on zenoh between two hosts on one machine (docs/remote.md): the rig side (plant
# emulator, pneumad armed, pneuma-bridge with [zenoh] on and user/password authentication) in
# this network namespace, the remote side in a namespace of its own joined by a veth pair,
# reaching the bridge only through 10.77.<n>.1:7447.
# The remote side checks, with clients nobody here wrote where the issue names them:
#  1. PyPI eclipse-zenoh (scripts/lib/zenoh_remote_check.py subscribe): fetches the JSON
#     Schemas by query, decodes every state message against them, seq without a gap; the
#     status and config queries against theirs;
#  2. a client without credentials and one with a wrong password get no session;
#  3. pneuma-logger record --remote writes an MCAP that python mcap reads: every decimated
#     sample in order (the bridge's seq as the MCAP sequence, gaps counted: zero here), the
#     summary agreeing;
#  4. remote commands: an allowed user's law switch applied and answered, another user's denied
#     by zenoh's access control, a remote arm refused (nobody is listed for it); the same with
#     pneuma-supervisor --remote (status, law, arm) and its exit codes; the viewer's law
#     switches on the exact key and on wildcard keys have no effect; a forged publication and
#     a forged status answer by the viewer reach no other client (remote nodes are read-only);
#  5. pneuma-supervisor --remote watch (the TUI, in tmux) as the operator: the axis's state
#     moving, its `l` key switching the law (applied), `a` refused by the bridge; it stays open
#     across the link cut of 6., shows the silence, then the state again and the gap;
#  6. the link cut for 12 s (longer than zenoh's 10 s lease: the session drops) and restored
#     mid-recording, then a flood of 2000 queries: the remote logger resumes by itself and
#     reports the gap (one gap of about 12 s of messages), the bridge keeps answering and
#     publishing through the flood;
#  7. a site's router (PyPI eclipse-zenoh in router mode, asking for users) on the remote side
#     and a second bridge on the rig side connecting to it as user `rig` (`mode = "peer"`,
#     `listen = []`): the remote logger records through the router, the router is stopped for
#     3 s and started again, and the recording resumes by itself with one gap reported;
#  8. the daemon stays Running to the end of its armed run and exits 0 (its overruns and
#     missed samples are printed: measured, not judged, on a shared host; the side-by-side
#     measurement is scripts/bridge-impact --zenoh).
# Needs root (network namespaces); SKIPPED without.
set -euo pipefail
cd "$(dirname "$0")/../.."
. scripts/lib/stack.sh
stack_require pneumad pneuma-plant pneuma-bridge pneuma-logger pneuma-supervisor
python3 -c 'import zenoh, mcap' || { echo "eclipse-zenoh or mcap missing (scripts/install-deps)"; exit 1; }
command -v tmux > /dev/null || { echo "tmux missing (scripts/deps/apt.txt)"; exit 1; }
if [ "$(id -u)" != 0 ] || ! ip netns add "pnz-probe-$$" 2>/dev/null; then
  echo "49-zenoh-remote: SKIPPED (network namespaces need root)"
  exit 0
fi
ip netns del "pnz-probe-$$"

run=$(mktemp -d)
axis="zen$$"
site="lab"
ns="pnz-$$"
n=$(( $$ % 200 + 20 ))
host_if="pnzh$$"; remote_if="pnzr$$"
host_ip="10.77.$n.1"; remote_ip="10.77.$n.2"
endpoint="tcp/$host_ip:7447"
router_endpoint="tcp/$remote_ip:7448"
watch_session="pnz-watch-$$"
cleanup() {
  local code=$?
  trap - EXIT
  [ "${#STACK_PIDS[@]}" -eq 0 ] || stack_stop INT "${STACK_PIDS[@]}"
  tmux kill-session -t "$watch_session" 2>/dev/null || true
  ip link del "$host_if" 2>/dev/null || true
  ip netns del "$ns" 2>/dev/null || true
  rm -rf "$run"
  exit "$code"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

# the two hosts
ip netns add "$ns"
ip link add "$host_if" type veth peer name "$remote_if"
ip link set "$remote_if" netns "$ns"
ip addr add "$host_ip/30" dev "$host_if"; ip link set "$host_if" up
ip netns exec "$ns" ip addr add "$remote_ip/30" dev "$remote_if"
ip netns exec "$ns" ip link set "$remote_if" up
ip netns exec "$ns" ip link set lo up
remote() { ip netns exec "$ns" "$@"; }

# the bridge's zenoh config: listens on the veth address only, asks for a user and password
printf 'viewer:%s\noperator:%s\n' "view-$$" "op-$$" > "$run/users"
printf 'view-%s\n' "$$" > "$run/viewer.password"
printf 'wrong\n' > "$run/wrong.password"
cat > "$run/bridge.toml" <<EOF
axis = "$axis"
wait_s = 30.0
[metrics]
listen = "127.0.0.1:0"
[foxglove]
enabled = false
[zenoh]
enabled = true
site = "$site"
listen = ["$endpoint"]
state_hz = 50.0
[zenoh.auth]
dictionary_file = "$run/users"
[zenoh.commands]
enabled = true
[zenoh.commands.allow]
set_law = ["operator"]
EOF

stack_bus auto
stack_check_config "$run/pneumad.toml" "$axis"
stack_spawn "$run/bridge.log" "$run/bridge.log" "$STACK_BIN/pneuma-bridge" --config "$run/bridge.toml"
bridge_pid=$STACK_PID
stack_plant --timeout 90 "$run/plant.log" "$run/plant.log" --clock realtime --seed 1 --rpdo-deadline-periods 20
plant_pid=$STACK_PID
stack_daemon --timeout 130 "$run/pneumad.log" "$run/pneumad.log" --arm --duration 90 \
  --stats-json "$run/stats.json"
daemon_pid=$STACK_PID
show_logs() { for f in bridge bridge-router router pneumad plant logger watch; do [ -f "$run/$f.log" ] && { echo "--- $f.log"; tail -n 20 "$run/$f.log"; }; done; return 0; }
fail() { echo "49-zenoh-remote: FAIL: $*"; show_logs; exit 1; }

# remote_record NAME SECONDS [ENDPOINT SITE]: pneuma-logger record --remote as the viewer, in
# the background ($logger_pid), into $run/NAME.mcap with its summary in $run/NAME-summary.json
remote_record() {
  remote "$STACK_BIN/pneuma-logger" record --remote "${3:-$endpoint}" --site "${4:-$site}" --axis "$axis" \
    --user viewer --password-file "$run/viewer.password" --out "$run/$1.mcap" --duration "$2" \
    --wait 40 --summary-json "$run/$1-summary.json" > "$run/logger.log" 2>&1 &
  logger_pid=$!
  STACK_PIDS+=("$logger_pid")
}
# record_done WHAT: waits for the remote recording, which must exit 0; prints its summary and gaps
record_done() {
  local status=0
  wait "$logger_pid" || status=$?
  [ "$status" -eq 0 ] || fail "pneuma-logger record --remote $1 exited with $status"
  grep "recorded\|gap" "$run/logger.log" | sed 's/^[^ ]* *//' || true
}
# expect_one_gap NAME MIN_MISSING WHAT: the recording NAME resumed by itself after one outage:
# exactly one gap of at least MIN_MISSING state messages, no bridge restart, >= 400 messages
expect_one_gap() {
  python3 - "$run/$1-summary.json" "$2" "$3" <<'EOF' || fail "the recording $3"
import json, sys
s = json.load(open(sys.argv[1]))["state"]
gaps, what = s["gaps"], sys.argv[3]
assert gaps["gaps"] == 1 and gaps["missing_cycles"] >= int(sys.argv[2]), s
assert gaps["restarts"] == 0, s
assert s["messages"] >= 400, s
print(f"{what}: {s['messages']} state messages, {gaps['gaps']} gap(s), {gaps['missing_cycles']} missing, resumed to seq {gaps['last_cycle']}")
EOF
}
# the bridge opens its zenoh side once it has found the daemon
for _ in $(seq 150); do
  grep -q "zenoh side up" "$run/bridge.log" && break
  sleep 0.2
done
grep -q "zenoh side up" "$run/bridge.log" || fail "the bridge's zenoh side did not come up"
# 3. the remote logger, 8 s from its first sample, beside the Python client
remote_record remote 8
sleep 1
# 1. the independent subscriber
remote python3 scripts/lib/zenoh_remote_check.py subscribe "$endpoint" "$site" "$axis" 4 viewer "view-$$" \
  || fail "the eclipse-zenoh subscriber"
# 2. no credentials, wrong credentials: no session at all
remote python3 scripts/lib/zenoh_remote_check.py refused "$endpoint" "$site" "$axis" "" "" \
  || fail "a client without credentials got through"
remote python3 scripts/lib/zenoh_remote_check.py refused "$endpoint" "$site" "$axis" viewer wrong \
  || fail "a client with a wrong password got through"

# 5. remote commands: the operator's law switch applied and answered, the viewer's denied by
# zenoh's access control, a remote arm refused (nobody is listed for it)
check=scripts/lib/zenoh_remote_check.py
remote python3 "$check" command "$endpoint" "$site" "$axis" viewer "view-$$" set_law '{"SetLaw":"Proportional"}' denied \
  || fail "the viewer's law switch"
remote python3 "$check" command "$endpoint" "$site" "$axis" operator "op-$$" arm '"Arm"' refused \
  || fail "a remote arm"
remote python3 "$check" command "$endpoint" "$site" "$axis" operator "op-$$" set_law '{"SetLaw":"Proportional"}' accepted \
  || fail "the operator's law switch"
sleep 0.5
law=$(remote python3 "$check" law "$endpoint" "$site" "$axis" operator "op-$$")
[ "$law" = 1 ] || fail "after the remote law switch the state says law $law, not 1 (proportional)"
echo "remote law switch: the state now says law 1 (proportional)"
# the viewer tries to switch back, on the exact key and on wildcard keys: no effect
remote python3 "$check" command "$endpoint" "$site" "$axis" viewer "view-$$" set_law '{"SetLaw":"VariableStructure"}' denied \
  || fail "the viewer's second law switch"
for wild in "pneuma/$site/*/command/set_law" "pneuma/**/command/set_law" "pneuma/$site/$axis/command/*"; do
  out=$(remote python3 "$check" command "$endpoint" "$site" "$axis" viewer "view-$$" "$wild" '{"SetLaw":"VariableStructure"}' refused 2>&1) \
    || out=$(remote python3 "$check" command "$endpoint" "$site" "$axis" viewer "view-$$" "$wild" '{"SetLaw":"VariableStructure"}' denied 2>&1) \
    || fail "the viewer's wildcard law switch on $wild: $out"
  echo "$out" | head -1
done
sleep 0.5
law=$(remote python3 "$check" law "$endpoint" "$site" "$axis" operator "op-$$")
[ "$law" = 1 ] || fail "the viewer's denied law switches changed the law to $law"
echo "the viewer's law switches had no effect: law still 1"
# remote nodes are read-only: the viewer's forged state and status reach nobody
remote python3 "$check" forge "$endpoint" "$site" "$axis" viewer "view-$$" operator "op-$$" \
  || fail "a forged publication or reply"
# the same through pneuma-supervisor --remote: status read-only for the viewer, the operator's
# law switch back to vsc accepted (exit 0), its arm refused by the bridge (exit 1)
printf 'op-%s\n' "$$" > "$run/operator.password"
supervisor() { remote "$STACK_BIN/pneuma-supervisor" --remote "$endpoint" --site "$site" --axis "$axis" "$@"; }
supervisor --user viewer --password-file "$run/viewer.password" status | head -3 \
  || fail "pneuma-supervisor --remote status"
supervisor --user operator --password-file "$run/operator.password" law vsc \
  || fail "pneuma-supervisor --remote law vsc (operator)"
sup_status=0; supervisor --user operator --password-file "$run/operator.password" arm || sup_status=$?
[ "$sup_status" -eq 1 ] || fail "pneuma-supervisor --remote arm exited $sup_status, not 1 (refused)"
sup_status=0; supervisor --user viewer --password-file "$run/viewer.password" --timeout 1 law prop || sup_status=$?
[ "$sup_status" -eq 3 ] || fail "the viewer's pneuma-supervisor --remote law prop exited $sup_status, not 3 (no answer: denied)"
sleep 0.5
law=$(remote python3 "$check" law "$endpoint" "$site" "$axis" operator "op-$$")
[ "$law" = 2 ] || fail "after the operator's law vsc and the viewer's denied law prop the law is $law, not 2"
echo "pneuma-supervisor --remote: the operator's law vsc applied, the viewer's law prop not: law 2"

# 5. the TUI over zenoh, as the operator, in a terminal on the remote side
tmux new-session -d -s "$watch_session" -x 160 -y 50 \
  "ip netns exec $ns $STACK_BIN/pneuma-supervisor --remote $endpoint --site $site --axis $axis --user operator --password-file $run/operator.password watch 2> $run/watch.log; echo \$? > $run/watch.status; sleep 30" \
  || fail "tmux new-session"
screen() { tmux capture-pane -p -t "$watch_session" 2>/dev/null; }
# wait_screen SECONDS TEXT...: one capture showing every TEXT
wait_screen() {
  local seconds=$1 text shown; shift
  for _ in $(seq $((seconds * 10))); do
    shown=$(screen)
    for text in "$@"; do case "$shown" in *"$text"*) ;; *) sleep 0.1; continue 2 ;; esac; done
    return 0
  done
  echo "--- the watch screen, never showing $*:"; screen; return 1
}
cycle_on_screen() { screen | grep -o ' cycle [0-9]*' | head -n 1 | tr -dc 0-9 || true; }
wait_screen 20 "$site/$axis (remote" "receiving from the bridge" " cycle " || fail "watch --remote: no state on the screen"
first_cycle=$(cycle_on_screen); sleep 1; second_cycle=$(cycle_on_screen)
[ -n "$first_cycle" ] && [ "${second_cycle:-0}" -gt "$first_cycle" ] \
  || fail "watch --remote: the cycle did not move ($first_cycle, then $second_cycle)"
echo "watch --remote: the screen's cycle moved from $first_cycle to $second_cycle"
tmux send-keys -t "$watch_session" l
wait_screen 10 "set_law: accepted" || fail "watch --remote: the operator's law key"
sleep 0.5
law=$(remote python3 "$check" law "$endpoint" "$site" "$axis" operator "op-$$")
[ "$law" = 1 ] || fail "after the watch's law key the state says law $law, not 1"
tmux send-keys -t "$watch_session" a
wait_screen 10 "arm: refused by the bridge" || fail "watch --remote: the arm key was not refused"
echo "watch --remote: the law key applied (law 1), the arm key refused by the bridge"

record_done "of the first 8 s"
python3 scripts/lib/zenoh_remote_check.py mcap "$run/remote.mcap" "$axis" 200 || fail "the remote MCAP"
python3 - "$run/remote-summary.json" <<'EOF' || fail "the remote logger's summary"
import json, sys
s = json.load(open(sys.argv[1]))
state = s["state"]
assert state["messages"] >= 200, state
assert state["gaps"]["gaps"] == 0 and state["gaps"]["missing_cycles"] == 0, state
assert state["undecodable"] == 0, state
assert s["diagnostics"]["messages"] >= 4, s["diagnostics"]
print(f"remote logger summary: {state['messages']} state messages, 0 gaps, {s['diagnostics']['messages']} diagnostics, {s['events']['messages']} events")
EOF

# 6. the link cut and restored while a second remote recording runs, then a query flood
remote_record cut 26
sleep 5
ip link set "$host_if" down
echo "link cut at $(date +%T)"
wait_screen 15 "no state from the bridge" || fail "watch --remote: the cut did not show"
sleep 12
ip link set "$host_if" up
echo "link restored at $(date +%T)"
wait_screen 30 "gap: " " cycle " || fail "watch --remote: no state or no gap after the link came back"
echo "watch --remote across the cut: $(screen | grep -o 'gap: [^(]*' | head -n 1)"
tmux send-keys -t "$watch_session" q
for _ in $(seq 50); do [ -s "$run/watch.status" ] && break; sleep 0.1; done
[ "$(cat "$run/watch.status" 2>/dev/null)" = 0 ] || fail "pneuma-supervisor --remote watch exited $(cat "$run/watch.status" 2>/dev/null) on q"
tmux kill-session -t "$watch_session" 2>/dev/null || true
remote python3 "$check" flood "$endpoint" "$site" "$axis" viewer "view-$$" 2000 || fail "the query flood"
record_done "across the cut"
# one gap of about 12 s at 50 Hz (the session dropped after the 10 s lease), then it resumed
expect_one_gap cut 300 "across the cut"

# 7. through a site's router, restarted mid-recording
printf 'rig:rig-%s\nviewer:view-%s\n' "$$" "$$" > "$run/router-users"
printf 'rig-%s\n' "$$" > "$run/rig.password"
start_router() {
  : > "$run/router.log"
  stack_spawn "$run/router.log" "$run/router.log" ip netns exec "$ns" python3 "$check" router "$router_endpoint" "$run/router-users"
  router_pid=$STACK_PID
  for _ in $(seq 100); do grep -q "router up" "$run/router.log" && return 0; sleep 0.1; done
  fail "the router did not come up"
}
start_router
cat > "$run/bridge-router.toml" <<EOF
axis = "$axis"
wait_s = 30.0
[metrics]
listen = "127.0.0.1:0"
[foxglove]
enabled = false
[zenoh]
enabled = true
site = "hall"
mode = "peer"
listen = []
connect = ["$router_endpoint"]
state_hz = 50.0
[zenoh.auth]
user = "rig"
password_file = "$run/rig.password"
EOF
stack_spawn "$run/bridge-router.log" "$run/bridge-router.log" "$STACK_BIN/pneuma-bridge" --config "$run/bridge-router.toml"
router_bridge_pid=$STACK_PID
# the second bridge answers through the router once it has connected (it retries in the background)
for _ in $(seq 30); do
  remote python3 "$check" law "$router_endpoint" hall "$axis" viewer "view-$$" > /dev/null 2>&1 && break
  sleep 0.5
done
law=$(remote python3 "$check" law "$router_endpoint" hall "$axis" viewer "view-$$") \
  || fail "no status through the router from the second bridge"
echo "through the router: status answered by the second bridge (law $law)"
remote_record router 20 "$router_endpoint" hall
sleep 6
stack_stop TERM "$router_pid"
echo "router stopped at $(date +%T)"
sleep 3
start_router
echo "router started again at $(date +%T)"
record_done "through the router"
# one gap: the messages of the 3 s without a router and of the reconnections after it
expect_one_gap router 100 "across the router's restart"

# 8. the daemon's armed run ends normally
daemon_status=0; wait "$daemon_pid" || daemon_status=$?
[ "$daemon_status" -eq 0 ] || fail "pneumad exited with $daemon_status"
python3 - "$run/stats.json" <<'EOF' || fail "the daemon's run"
import json, sys
s = json.load(open(sys.argv[1]))
print("daemon: " + ", ".join(f"{k} {s[k]}" for k in ("cycles", "overruns", "missed_samples") if k in s))
EOF
stack_stop INT "$plant_pid" "$router_pid"
kill -INT "$router_bridge_pid"
router_bridge_status=0; wait "$router_bridge_pid" || router_bridge_status=$?
[ "$router_bridge_status" -eq 0 ] || fail "the router's pneuma-bridge exited with $router_bridge_status on SIGINT"
kill -INT "$bridge_pid"
bridge_status=0; wait "$bridge_pid" || bridge_status=$?
STACK_PIDS=()
[ "$bridge_status" -eq 0 ] || fail "pneuma-bridge exited with $bridge_status on SIGINT"
grep "^zenoh:" "$run/bridge.log" || true
echo "49-zenoh-remote: ok"
