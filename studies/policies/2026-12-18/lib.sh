# run NAME CMD...: timing line to /work/runs/q/queue.log, output to /work/runs/q/NAME.{out,err}
run() { local name=$1; shift; local t0=$(date +%s);
  echo "$(date -u +%T) start $name load $(cut -d' ' -f1 /proc/loadavg)" >> /work/runs/q/queue.log
  (cd /work/main && nice -n 5 "$@" > /work/runs/q/$name.out 2> /work/runs/q/$name.err); local rc=$?
  echo "$(date -u +%T) done $name rc=$rc $(( $(date +%s) - t0 )) s load $(cut -d' ' -f1 /proc/loadavg)" >> /work/runs/q/queue.log; }
J=.venv/bin/jaxflock
