# The nbv network served for RoIs (README: Surface input): nbv_coverage.yaml without the
# surface input, trained on the same coverage labels (the RoI task scores slots by its
# visibility model alone). It was the shipped coverage network before; on the validation RoIs
# it kept a higher success than the network with the surface input. Also the base of the
# ablations made with it (nbv_coverage_parts48.yaml, nbv_coverage_occluders.yaml).
# `viewplan train-nbv --config nbv_roi.yaml` (9.5 min on 2 cores with nbv_coverage's caches).
base: nbv_coverage.yaml
geometry:
  surface_feature: false
  evidence_deg: 60.0              # serving: chosen on the validation RoIs (README: Evidence
                                  # of the views taken, RoIs; 0 before)
  serve_points: 2048              # serving: the network on up to 2,048 state points, the
                                  # tracker's whole state (0: the trained 512; chosen on the
                                  # validation RoIs, README: The network on the whole state)
