"""Parameter identification of the flock model (Section VII of the paper).

* ``tracks``: reading and validating CSV / Parquet tracks, smoothing and differencing;
* ``step_response``: the egret method of Section VII-A (first-order step response, eq. 19);
* ``lstsq``: least squares of eq. (4) on finite-differenced tracks (Section VII-B, every gain);
* ``gradient``: multiple-shooting fit through the differentiable simulator (optax + LM), vmapped
  over many flocks;
* ``synthetic``: tracks with known gains (shares only the simulator with the fitting code).
"""
from jaxflock.identify.tracks import (BirdTracks, PointTrack, Smoothing, TrackError,  # noqa: F401
                                      derivatives, load_birds, load_point)
from jaxflock.identify.step_response import fit_step_response  # noqa: F401
from jaxflock.identify.lstsq import fit_lstsq, fit_lstsq_arrays  # noqa: F401

__all__ = ["BirdTracks", "PointTrack", "Smoothing", "TrackError", "derivatives", "load_birds",
           "load_point", "fit_step_response", "fit_lstsq", "fit_lstsq_arrays"]
