"""Policy optimisation on the batch simulator: an evolution strategy (``es``),
training with checkpoints (``train``), a trained policy's folder (``store``) and its evaluation
against m-waypoint (``evaluate``)."""
