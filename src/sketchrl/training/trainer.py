"""The training loop: sampler -> learner, rounds of the curriculum, the run folder.

The run folder's format is documented in :mod:`sketchrl.training.runs`.
"""
