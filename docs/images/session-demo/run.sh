#!/bin/bash
# A smoke session from the console in tmux (operator keys), the participant's display under Xvfb :99.
set -u
D=/tmp/demo15; PY=/work/main/.venv/bin/python; EP=tcp/127.0.0.1:7491
export DISPLAY=:99
rm -rf $D/rec; mkdir -p $D/rec
cap() { tmux capture-pane -p -t hx > $D/tmux/$1.txt; xwd -root -silent > $D/x/$1.xwd && $PY $D/xwd2png.py $D/x/$1.xwd $D/x/$1.png >/dev/null 2>&1; rm -f $D/x/$1.xwd; echo "$(date +%T) $1"; }
tmux kill-session -t hx 2>/dev/null
# the participant's display, started by hand (the console uses it) with screenshots of each screen
tmux new-session -d -s hx -x 150 -y 48 "cd $D && DISPLAY=:99 $PY -m hoexp console smoke --subject 1 --recordings $D/rec --display session --pilot model --speed 2 --countdown-s 2 --endpoint $EP; sleep 600"
sleep 1
(cd $D && DISPLAY=:99 $PY -m hoexp display smoke --size 1024x768 --screenshot-dir $D/shots --endpoint $EP > $D/display.log 2>&1 &)
sleep 14; cap 01-idle
tmux send-keys -t hx s; sleep 3; cap 02-countdown
sleep 5; cap 03-running
sleep 10; cap 04-after-run
tmux send-keys -t hx b; sleep 3; cap 05-break
tmux send-keys -t hx b; sleep 2
tmux send-keys -t hx s; sleep 7; tmux send-keys -t hx a; sleep 1; tmux send-keys -t hx "the participant sneezed"; sleep 1; cap 06-abort-reason
tmux send-keys -t hx Enter; sleep 6; cap 07-aborted
tmux send-keys -t hx n; sleep 1; tmux send-keys -t hx "subject asked for water after C0" Enter; sleep 1
for i in 1 2 3 4 5 6; do tmux send-keys -t hx s; sleep 22; cap 08-run-$i; done
sleep 5; cap 09-complete
