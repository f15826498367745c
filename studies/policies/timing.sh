J=.venv/bin/jaxflock
run() { name=$1; shift; s=$(date +%s); nice -n 5 $J dpmin "$@" --json > /work/runs/st_timing/$name.json 2>/work/runs/st_timing/$name.err; e=$(date +%s); echo "$name $((e-s)) s load $(cut -d' ' -f1 /proc/loadavg)" >> /work/runs/st_timing/times.txt; }
run mw8 --preset paper-fig16 --lo 300 --hi 1300 --candidates 8 --tol 10
run hold5 --preset paper-fig17 --set policy=hold --lo 25 --hi 425 --candidates 8 --tol 5
run drive5 --preset paper-fig17 --set policy=drive --lo 25 --hi 625 --candidates 8 --tol 5
run param5 --preset paper-fig17 --set policy=policies/param-fig17 --lo 25 --hi 425 --candidates 8 --tol 5
run hold8 --preset paper-fig16 --set policy=hold --lo 25 --hi 1025 --candidates 8 --tol 10
run param8 --preset paper-fig16 --set policy=policies/param-fig17 --lo 25 --hi 1025 --candidates 8 --tol 10
run drive8 --preset paper-fig16 --set policy=drive --lo 25 --hi 1025 --candidates 8 --tol 10
