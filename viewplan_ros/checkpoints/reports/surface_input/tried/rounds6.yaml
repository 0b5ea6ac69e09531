# Tried with the surface input (README: Surface input), not shipped: 2 more DAgger rounds,
# resumed from the shipped run (`viewplan train-nbv --config .../tried/rounds6.yaml --resume`).
base: ../../../../config/nbv_coverage.yaml
dagger: {rounds: 6, beta: [1.0, 0.5, 0.25, 0.0, 0.0, 0.0]}
geometry: {evidence_deg: 0.0}  # as evaluated (before the evidence existed)
