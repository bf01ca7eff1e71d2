#!/bin/bash
# Issue 21: every way of stopping a run, as an operator does it — the console in tmux, the
# participant's display under Xvfb, the platform stand-in — and what each left in the recording
# (check.py: the tick of the request, the first ramp tick, the reason) and on the machine (exit
# status, processes). Needs Debian's xvfb and tmux. Usage: run.sh [OUT_DIR]
set -u
OUT=${1:-/tmp/stopdemo}; PY=${PY:-$(cd "$(dirname "$0")/../../.." && pwd)/.venv/bin/python}
HERE=$(cd "$(dirname "$0")" && pwd)
EP=tcp/127.0.0.1:7493; export DISPLAY=:98
rm -rf "$OUT"; mkdir -p "$OUT"
Xvfb :98 -screen 0 1280x1024x24 >/dev/null 2>&1 & XVFB=$!
sleep 1
# the smoke plan with a longer run-in, so every key lands while the platform moves (subject 2 flies C3 first)
# (a platform silence of up to 0.5 s tolerated: on a loaded 2-core machine the 100 ms check ends runs
# as invalid before the key comes; this script is about stopping, not platform faults)
sed -e 's/^name: smoke/name: stopdemo/' -e 's/^platform: {delay_s: 0.030}/platform: {delay_s: 0.030, silence_timeout_s: 0.5}/' \
  "$HERE/../../../experiment_plans/smoke.yaml" > "$OUT/stopdemo.yaml"
left() {  # the processes of this station still running, polled up to 20 s for none
  for _ in $(seq 40); do [ -z "$(pgrep -f -- "-m hoexp .*--endpoint $EP")" ] && break; sleep 0.5; done
  n=$(pgrep -f -- "-m hoexp .*--endpoint $EP" | wc -l); echo "$n"
  [ "$n" = 0 ] || ps -o pid,args -p "$(pgrep -d, -f -- "-m hoexp .*--endpoint $EP")" >> "$OUT/left.txt"
}
console() {  # $1 = label: a new console session for subject 2, waits until its first run moves
  tmux kill-session -t sd 2>/dev/null
  tmux new-session -d -s sd -x 160 -y 50 "cd $OUT && $PY -m hoexp console stopdemo.yaml --subject 2 --recordings $OUT/rec-$1 --display session --pilot model --countdown-s 1 --endpoint $EP; echo rc=\$? > $OUT/rc-$1; sleep 3"
  for _ in $(seq 60); do tmux capture-pane -p -t sd | grep -q "platform alive" && break; sleep 0.5; done
  tmux send-keys -t sd s
  for _ in $(seq 80); do tmux capture-pane -p -t sd | grep -qE "t +([3-9]|[1-9][0-9])\.[0-9]/" && break; sleep 0.25; done
}
report() {  # $1 = label
  for _ in $(seq 120); do [ -f "$OUT/rc-$1" ] && break; sleep 0.5; done
  echo "$( "$PY" "$HERE/check.py" "$OUT/rec-$1" "$1" ) | console $(cat "$OUT/rc-$1" 2>/dev/null || echo 'rc=still running') | processes left: $(left)" | tee -a "$OUT/results.txt"
  pkill -f -- "--endpoint $EP"; sleep 1
}
console a; tmux send-keys -t sd a; sleep 2; tmux capture-pane -p -t sd > "$OUT/a-asks.txt"
tmux send-keys -t sd "the participant sneezed" Enter; sleep 4; tmux capture-pane -p -t sd > "$OUT/a-after.txt"
tmux send-keys -t sd q; sleep 3; report a
console q; tmux send-keys -t sd q; sleep 1; tmux capture-pane -p -t sd > "$OUT/q-asks.txt"; tmux send-keys -t sd y; report q
console ctrlq; tmux send-keys -t sd C-q; sleep 1; tmux send-keys -t sd y; report ctrlq
console ctrlc; tmux send-keys -t sd C-c; report ctrlc
console sigterm; kill -TERM "$(pgrep -f -- "^$PY -m hoexp console stopdemo.yaml")"; report sigterm
console sighup; tmux kill-session -t sd; echo "rc=(terminal closed)" > "$OUT/rc-sighup"; report sighup
kill $XVFB
