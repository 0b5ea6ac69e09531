# Tried with the surface input (README: Surface input), not shipped: twice the training parts.
# `viewplan train-nbv --config viewplan_ros/checkpoints/reports/surface_input/tried/parts48.yaml`
base: ../../../../config/nbv_coverage.yaml
parts: {set_seed: 0, train: 48, val: 8}
geometry: {evidence_deg: 0.0}  # as evaluated (before the evidence existed)
