"""Running the command line in-process, for the tests of bad input."""
import contextlib
import io

from jaxflock import cli


def run(argv):
    """(rc, stdout, stderr) of ``jaxflock ARGV`` in-process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = cli.main([str(a) for a in argv])
        except SystemExit as exc:
            rc = exc.code
    return rc, out.getvalue(), err.getvalue()


def refused(argv, *words):
    """The command exits 2 with one line (no traceback) holding every one of ``words``;
    returns that line."""
    rc, out, err = run(argv)
    assert rc == 2, (argv, rc, err)
    assert "Traceback" not in err and "unexpected error" not in err, err
    last = err.strip().splitlines()[-1]
    for w in words:
        assert w in last, (argv, last)
    return last


def tree_hash(folder):
    """{relative path: sha256} of every file under ``folder`` but the lock: a folder's content,
    to show that a refused command left it as it was."""
    import hashlib
    import os

    h = {}
    for root, _, names in os.walk(folder):
        for f in names:
            if f != ".lock":
                p = os.path.join(root, f)
                with open(p, "rb") as fh:
                    h[os.path.relpath(p, folder)] = hashlib.sha256(fh.read()).hexdigest()
    return h
