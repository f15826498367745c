"""What every example shares: where its figure goes, and how small a run to make.

Each example takes ``--out DIR`` (default: ``$JAXFLOCK_EXAMPLES_OUT``, else a ``jaxflock-examples``
folder in the system's temporary folder) and writes its figure there. ``JAXFLOCK_EXAMPLES_QUICK=1``
shrinks every run (fewer seeds, generations, scenarios) so that the test suite can run them all in
about two minutes of CPU; the numbers then mean less, the code is the same.
"""
import argparse
import os
import tempfile


def out_dir(description: str) -> str:
    """Parse ``--out DIR`` and return the folder (created) the example writes into."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--out", default=os.environ.get(
        "JAXFLOCK_EXAMPLES_OUT", os.path.join(tempfile.gettempdir(), "jaxflock-examples")),
        help="folder for the figure (default: $JAXFLOCK_EXAMPLES_OUT or a temporary folder)")
    out = ap.parse_args().out
    os.makedirs(out, exist_ok=True)
    return out


def quick() -> bool:
    """True when ``JAXFLOCK_EXAMPLES_QUICK`` is set to a non-empty value other than 0."""
    return os.environ.get("JAXFLOCK_EXAMPLES_QUICK", "0") not in ("", "0")
