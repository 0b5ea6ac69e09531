# As nbv_roi.yaml (nbv_coverage.yaml without the surface input) with the z-buffer splatted from 2,048 state points (the paper's m, the
# tracker's default state) instead of the network's own 512: sparse discs leave gaps through
# which side views see into bores (README: Denser occluders). The policy takes the occluders
# from the V2 state it is sent, so it is served with a state of at least 2,048 points.
# `viewplan train-nbv --config nbv_coverage_occluders.yaml`.
base: nbv_roi.yaml  # the network without the surface input, as tried then
geometry:
  occluder_points: 2048          # state points the z-buffer is splatted from (0: the 512)
  surface_gate: false            # as evaluated (README: Denser occluders, before the gate)
