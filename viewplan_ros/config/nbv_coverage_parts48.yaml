# As nbv_roi.yaml (nbv_coverage.yaml without the surface input) with twice the training parts (48 instead of 24), tried in issue 10
# for the test parts, where nbv is furthest from greedy; not shipped (README: More training
# parts). `viewplan train-nbv --config nbv_coverage_parts48.yaml` (22 min, 24 more caches).
base: nbv_roi.yaml  # the network without the surface input, as tried then
parts: {set_seed: 0, train: 48, val: 8}
geometry:
  surface_gate: false            # as evaluated (README: More training parts, before the gate)
