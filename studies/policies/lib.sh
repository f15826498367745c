J=.venv/bin/jaxflock
run() { name=$1; spec=$2; shift 2; s=$(date +%s); echo "$(date -u +%H:%M:%S) start $name" >> /work/runs/st/queue.log
  nice -n 5 $J sweep sweeps/policies/$spec.toml --out /work/runs/st/$name --no-progress "$@" > /work/runs/st/$name.log 2>&1
  echo "$(date -u +%H:%M:%S) done $name rc=$? $(( $(date +%s)-s )) s load $(cut -d' ' -f1 /proc/loadavg)" >> /work/runs/st/queue.log; }
