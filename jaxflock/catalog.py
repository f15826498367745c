"""Names the command line lists in its help and choices, importable without JAX: a ``--help``
or a mistyped option answers in a fraction of a second. The modules that define what each name
means (``jaxflock.presets``, ``jaxflock.stability``, the policy registry) agree with this list (a test checks it)."""

__all__ = ["PRESET_NAMES", "STABILITY_SHAPES", "POLICY_KEYS", "PROTOCOL_NAMES"]

#: the named scenarios of ``jaxflock.presets`` (its ``names()``, in that order)
PRESET_NAMES = ("paper-fig16", "paper-fig17", "paper-fig18", "paper")

#: start shapes of the Section III equilibrium search (``jaxflock.stability``)
STABILITY_SHAPES = ("3d", "dense", "linear", "split")

#: the ``policy.KEY`` keys each registered policy declares (``Policy.keys`` in
#: ``jaxflock.herding.policies``), so that ``jaxflock keys`` lists them without loading JAX
POLICY_KEYS = {
    "hold": ("angle_deg", "radius", "arrive"),
    "drive": ("standoff", "correct", "spread_deg", "arrive"),
    "param": ("theta",),
    "mlp": ("theta",),
    "mwaypoint": ("theta",),
}

#: the evaluation protocols of ``jaxflock.optimise.protocol`` (its ``names()``, in that order)
PROTOCOL_NAMES = ("heldout-v1", "heldout-v1-half", "smoke-v1")
