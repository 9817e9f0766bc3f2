# The baseline of the worked example in docs/whatif.md: the paper's model with a 1 kg neonate.
# model.surge_moment is stated so that the example's numbers do not follow a changed default.
estimator:
  ros__parameters:
    model:
      m: 1.0
      surge_moment: paper
