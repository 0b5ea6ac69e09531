# The ablation's other arm: sac_coverage_demo.yaml without demonstrations (SAC from scratch,
# sac.learning_starts random steps first), same objects, budget and everything else.
base: sac_coverage_demo.yaml
demonstrations: {enabled: false}
