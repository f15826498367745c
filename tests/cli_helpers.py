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
