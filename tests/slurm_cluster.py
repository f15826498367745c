"""A real single-node Slurm cluster for the tests (and for measuring docs/cluster.md).

``SingleNodeSlurm`` writes a minimal ``slurm.conf`` for this host into a fresh temporary folder,
starts its own ``munged`` (own key and socket), ``slurmctld`` and ``slurmd`` in the foreground
as child processes, waits until the node is idle, and on ``stop()`` cancels the cluster's jobs,
stops each daemon it started by its process id and removes the folder. Nothing outside the
folder is written (no /etc/slurm, no system munged). Client commands (sbatch, squeue, scancel,
and dask-jobqueue through them) find the cluster through ``SLURM_CONF``: ``env()``.

``ensure_slurm()`` installs Debian's slurm-wlm and munge with apt-get when they are missing
(root only; services are kept from starting during the install); it returns None when they are
usable, else the one-line reason they are not.

As a script, it runs one command on a fresh cluster and stops it:
``python tests/slurm_cluster.py [--gpus G] -- jaxflock sweep sweeps/smoke.toml --out o \
--scheduler slurm:2``
"""
from __future__ import annotations

import atexit
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

DAEMONS = ("munged", "slurmctld", "slurmd")
CLIENTS = ("sbatch", "squeue", "scancel", "sinfo")
_SBIN = ("/usr/sbin", "/sbin")


def _which(name: str) -> str | None:
    return shutil.which(name) or next((os.path.join(d, name) for d in _SBIN
                                       if os.access(os.path.join(d, name), os.X_OK)), None)


def missing() -> list[str]:
    return [p for p in DAEMONS + CLIENTS if _which(p) is None]


def ensure_slurm(log=sys.stderr) -> str | None:
    """Install slurm-wlm + munge if missing. None when usable, else the reason (one line)."""
    if not missing():
        return None
    apt = shutil.which("apt-get")
    if apt is None:
        return f"Slurm not installed ({', '.join(missing())} missing) and apt-get unavailable"
    if os.geteuid() != 0:
        return f"Slurm not installed ({', '.join(missing())} missing) and not root for apt-get"
    print("slurm_cluster: installing slurm-wlm and munge with apt-get", file=log, flush=True)
    policy = "/usr/sbin/policy-rc.d"  # keep the packages' services from starting
    made_policy = not os.path.exists(policy)
    if made_policy:
        with open(policy, "w") as f:
            f.write("#!/bin/sh\nexit 101\n")
        os.chmod(policy, 0o755)
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    try:
        tail = ""
        for cmd in ([apt, "update", "-q"],
                    [apt, "install", "-y", "-q", "--no-install-recommends", "slurm-wlm",
                     "munge"]):
            r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
            tail = (r.stderr.strip() or r.stdout.strip()).splitlines()[-1:] or [""]
            if r.returncode != 0 and cmd[1] == "install":
                return f"apt-get install slurm-wlm munge failed (rc {r.returncode}): {tail[0]}"
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"apt-get install slurm-wlm munge failed: {exc}"
    finally:
        if made_policy:
            os.remove(policy)
    if missing():
        return f"after apt-get install, still missing: {', '.join(missing())}"
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class SlurmError(RuntimeError):
    pass


class SingleNodeSlurm:
    """A one-node Slurm cluster on this host, in its own temporary folder."""

    def __init__(self, partition: str = "cpu", gpus: int = 0):
        """``gpus`` > 0 also declares that many GPUs as a generic resource of the node (counted
        by Slurm, no device files: jobs still see the CPU) and a ``gpu`` partition, to run the
        GPU-partition recipe of docs/cluster.md (``--gres=gpu:1`` per worker job) here."""
        self.dir = tempfile.mkdtemp(prefix="jaxflock-slurm-")
        self.partition = partition
        self.gpus = int(gpus)
        self.procs: dict[str, subprocess.Popen] = {}
        self.host = socket.gethostname().split(".")[0]
        self.conf = os.path.join(self.dir, "slurm.conf")

    # -- environment ----------------------------------------------------------------------
    def env(self, base: dict | None = None) -> dict:
        env = dict(os.environ if base is None else base)
        env["SLURM_CONF"] = self.conf
        env["PATH"] = env.get("PATH", "") + "".join(f":{d}" for d in _SBIN)
        return env

    def cmd(self, *args: str, check: bool = True, timeout: float = 30) -> str:
        r = subprocess.run(list(args), env=self.env(), capture_output=True, text=True,
                           timeout=timeout)
        if check and r.returncode != 0:
            raise SlurmError(f"{' '.join(args)}: rc {r.returncode}: {r.stderr.strip()}")
        return r.stdout

    # -- lifecycle ------------------------------------------------------------------------
    def _node_line(self) -> str:
        """This host's NodeName line as slurmd -C reports it (CPUs, sockets, RealMemory)."""
        out = subprocess.run([_which("slurmd"), "-C"], capture_output=True, text=True,
                             timeout=30).stdout
        line = next((ln for ln in out.splitlines() if ln.startswith("NodeName=")), "")
        fields = [f for f in line.split() if not f.startswith(("NodeName=", "UpTime="))]
        if not fields:
            fields = [f"CPUs={os.cpu_count() or 1}"]
        if self.gpus:
            fields.append(f"Gres=gpu:{self.gpus}")
        return f"NodeName={self.host} NodeAddr=127.0.0.1 {' '.join(fields)} State=UNKNOWN"

    def write_config(self) -> None:
        d = self.dir
        for sub in ("state", "spool", "munge"):
            os.makedirs(os.path.join(d, sub), mode=0o700, exist_ok=True)
        with open(os.path.join(d, "munge", "munge.key"), "wb") as f:
            f.write(os.urandom(1024))
        os.chmod(os.path.join(d, "munge", "munge.key"), 0o600)
        lines = [
            "ClusterName=jaxflocktest",
            f"SlurmctldHost={self.host}(127.0.0.1)",
            f"SlurmctldPort={_free_port()}",
            f"SlurmdPort={_free_port()}",
            "SlurmUser=root", "SlurmdUser=root",
            "AuthType=auth/munge", "CredType=cred/munge",
            f"AuthInfo=socket={d}/munge/munge.socket",
            f"StateSaveLocation={d}/state", f"SlurmdSpoolDir={d}/spool",
            f"SlurmctldPidFile={d}/slurmctld.pid", f"SlurmdPidFile={d}/slurmd.pid",
            f"SlurmctldLogFile={d}/slurmctld.log", f"SlurmdLogFile={d}/slurmd.log",
            "ProctrackType=proctrack/linuxproc", "TaskPlugin=task/none",
            "JobAcctGatherType=jobacct_gather/none",
            "AccountingStorageType=accounting_storage/none",
            "JobCompType=jobcomp/none", "MpiDefault=none",
            "SchedulerType=sched/backfill", "SelectType=select/cons_tres",
            "SelectTypeParameters=CR_Core",
            "ReturnToService=2", "SlurmctldTimeout=30", "SlurmdTimeout=30", "InactiveLimit=0",
            "KillWait=5", "MinJobAge=5", "SchedulerParameters=sched_interval=2",
            self._node_line(),
            f"PartitionName={self.partition} Nodes={self.host} Default=YES MaxTime=INFINITE "
            "State=UP",
        ]
        if self.gpus:
            lines += ["GresTypes=gpu", f"PartitionName=gpu Nodes={self.host} MaxTime=INFINITE "
                      "State=UP"]
            for i in range(self.gpus):  # stand-in device files (Slurm needs a File for a GPU)
                open(os.path.join(d, f"fakegpu{i}"), "w").close()
            with open(os.path.join(d, "gres.conf"), "w") as f:
                f.write(f"NodeName={self.host} Name=gpu File={d}/fakegpu[0-{self.gpus - 1}]\n")
        with open(self.conf, "w") as f:
            f.write("\n".join(lines) + "\n")

    def _start(self, name: str, args: list[str]) -> None:
        log = open(os.path.join(self.dir, f"{name}.stdout"), "wb")
        self.procs[name] = subprocess.Popen([_which(name)] + args, env=self.env(), stdout=log,
                                            stderr=subprocess.STDOUT, start_new_session=True)
        log.close()
        time.sleep(0.5)
        if self.procs[name].poll() is not None:
            raise SlurmError(f"{name} exited at start (rc {self.procs[name].returncode}): "
                             f"{self.log_tail(name)}")

    def log_tail(self, name: str, lines: int = 5) -> str:
        out = []
        for suffix in (".log", ".stdout"):
            p = os.path.join(self.dir, name + suffix)
            if name == "munged":
                p = os.path.join(self.dir, "munge", "munged" + suffix)
            if os.path.exists(p):
                with open(p, errors="replace") as f:
                    out += f.read().splitlines()[-lines:]
        return " | ".join(out)

    def start(self, timeout: float = 120) -> "SingleNodeSlurm":
        atexit.register(self.stop)  # also on an exception or SIGTERM (see main) in between
        self.write_config()
        m = os.path.join(self.dir, "munge")
        self._start("munged", ["-F", "--force", f"--socket={m}/munge.socket",
                               f"--key-file={m}/munge.key", f"--pid-file={m}/munged.pid",
                               f"--log-file={m}/munged.log", f"--seed-file={m}/munged.seed"])
        self._wait(lambda: os.path.exists(f"{m}/munge.socket"), 20, "munged socket")
        self._start("slurmctld", ["-D", "-i", "-f", self.conf])
        self._start("slurmd", ["-D", "-f", self.conf, "-N", self.host])
        self._wait(self.node_idle, timeout, f"node {self.host} idle")
        return self

    def node_idle(self) -> bool:
        for name, p in self.procs.items():
            if p.poll() is not None:
                raise SlurmError(f"{name} died (rc {p.returncode}): {self.log_tail(name)}")
        r = subprocess.run(["sinfo", "-h", "-n", self.host, "-o", "%T"], env=self.env(),
                           capture_output=True, text=True, timeout=30)
        return r.returncode == 0 and r.stdout.strip() == "idle"

    def _wait(self, cond, timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return
            time.sleep(0.5)
        raise SlurmError(f"timed out after {timeout:.0f} s waiting for {what}; slurmctld: "
                         f"{self.log_tail('slurmctld')}; slurmd: {self.log_tail('slurmd')}")

    def jobs(self, name: str | None = None, state: str | None = None) -> list[str]:
        args = ["squeue", "-h", "-o", "%i"]
        if name:
            args += ["-n", name]
        if state:
            args += ["-t", state]
        return self.cmd(*args).split()

    def stop(self) -> None:
        """Cancel every job, stop each daemon this object started (by pid), remove the folder."""
        try:
            if "slurmctld" in self.procs and self.procs["slurmctld"].poll() is None:
                self.cmd("scancel", "--full", "-u", str(os.geteuid()), check=False)
                end = time.monotonic() + 30
                while time.monotonic() < end and self.jobs():
                    time.sleep(0.5)
        except (SlurmError, OSError, subprocess.TimeoutExpired):
            pass
        for name in ("slurmd", "slurmctld", "munged"):
            p = self.procs.pop(name, None)
            if p is None or p.poll() is not None:
                continue
            os.kill(p.pid, signal.SIGTERM)
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.kill(p.pid, signal.SIGKILL)
                p.wait(timeout=10)
        shutil.rmtree(self.dir, ignore_errors=True)

    def __enter__(self):
        try:
            return self.start()
        except BaseException:
            self.stop()
            raise

    def __exit__(self, *exc):
        self.stop()


def main(argv: list[str]) -> int:
    gpus = 0
    if "--" in argv:
        head, argv = argv[:argv.index("--")], argv[argv.index("--") + 1:]
        if head[:1] == ["--gpus"] and len(head) == 2 and head[1].isdigit():
            gpus = int(head[1])
        elif head:
            argv = []
    if not argv:
        print("usage: python tests/slurm_cluster.py [--gpus G] -- COMMAND...", file=sys.stderr)
        return 2
    reason = ensure_slurm()
    if reason:
        print(f"slurm_cluster: {reason}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))  # stop the daemons on a kill
    t0 = time.monotonic()
    with SingleNodeSlurm(gpus=gpus) as cluster:
        print(f"slurm_cluster: node {cluster.host} idle after {time.monotonic() - t0:.1f} s "
              f"(SLURM_CONF={cluster.conf})", file=sys.stderr, flush=True)
        t1 = time.monotonic()
        rc = subprocess.call(argv, env=cluster.env())
        print(f"slurm_cluster: command rc {rc}, {time.monotonic() - t1:.1f} s", file=sys.stderr)
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
