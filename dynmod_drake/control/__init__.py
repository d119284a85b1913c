"""The outer-loop controller of the paper: the laws (pure functions), the
regressors and kinematic models, the sampled blocks (kinematic loops,
filter, observer, dynamic loop, kinematic baseline) and
``OuterLoopController``, the Diagram that holds them (``OuterLoop``: the
same systems added straight into a builder of yours). Nothing here knows the
simulated robot: it reads the measured state and the model file."""
