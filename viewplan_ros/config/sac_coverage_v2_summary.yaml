# sac_coverage_v2.yaml with the unseen summary appended to the encoder's features (centroid
# and direction of the unseen points, seen centroid, unseen fraction).
base: sac_coverage_v2.yaml
encoder: {unseen_summary: true}
