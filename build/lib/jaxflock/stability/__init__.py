"""A stability certificate for flock equilibria (Section III): equilibrium, Jacobian, spectrum.

Steps, each a function of its own:

1. ``initial_flock`` builds a start shape (3-D lattice patch, planar hexagonal patch, line, or two
   separated clusters); ``find_equilibrium`` relaxes it with the project's own integrator
   (``flock_rollout`` as in ``flocks.relax``, eq. 4 with no pursuer), then polishes the result by Newton's method on the
   co-moving force of eq. (7) until the residual is at rounding level, and kicks it off any
   unstable equilibrium it lands on (a saddle) and repeats. Planar starts stay planar.
2. ``jacobian`` is ``jax.jacfwd`` of the co-moving dynamics (eq. 7) on the 6n state
   ``[x~, v~]`` in the paper's component-major order (all x_1 components, then x_2, then x_3:
   exactly the project's birds-last ``(3, n)`` layout flattened), i.e. G of eq. (9).
   ``closed_form_jacobian`` is the hand linearisation: eq. (10) where every edge sits at R_safe,
   and the full one (with the pre-stress term ``Q(e0) de``) elsewhere.
3. ``analyse`` reads G's spectrum: zero eigenvalues counted with a tolerance scaled to the
   spectrum, Assumption 1 (A has exactly six zero eigenvalues, its null space the rigid motions
   N_u of Lemma 1), Assumption 2 (nonpositive real parts, a semisimple zero eigenvalue, a null
   space ``[n; 0]`` with ``n`` in N(A)), the CG modes (eigenvalue -k_g, three times) and the
   slowest internal decay rate against k_g (the time-scale separation of Section III-C). For a
   planar equilibrium G splits into in-plane and out-of-plane blocks, reported apart.

Everything after the relaxation runs in NumPy float64 on small matrices (6n x 6n); call it with
``jax_enable_x64`` on (the CLI does) for a meaningful zero count. docs/theory.md has the
derivations and the findings for Table I.

Modules: ``jacobian`` (eq. 7, G of eq. 9, eq. 10, rigid modes), ``equilibrium`` (start shapes,
the search), ``certificate`` (the spectrum, Assumptions 1-2, ``certify``). The spectrum figure
is ``jaxflock.plot.plot_spectrum``.
"""
from jaxflock.stability.jacobian import (RESIDUAL_RTOL, ZERO_RTOL, _flat, closed_form_jacobian,
                                         comoving_force, comoving_rhs, jacobian, rigid_modes,
                                         split_jacobian)
from jaxflock.stability.equilibrium import SHAPES, Equilibrium, find_equilibrium, initial_flock
from jaxflock.stability.certificate import StabilityReport, analyse, certify

__all__ = ["SHAPES", "initial_flock", "comoving_rhs", "comoving_force", "jacobian",
           "split_jacobian", "closed_form_jacobian", "rigid_modes", "Equilibrium",
           "find_equilibrium", "StabilityReport", "analyse", "certify", "ZERO_RTOL",
           "RESIDUAL_RTOL"]
