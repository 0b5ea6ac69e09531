# sac_roi.yaml with the unseen summary appended to the encoder's features (centroid and
# direction of the unseen RoI points, seen centroid, unseen fraction): the actor can aim at
# the RoI from the first updates instead of settling on one view for every state.
base: sac_roi.yaml
encoder: {unseen_summary: true}
