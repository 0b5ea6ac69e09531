# SAC from oracle demonstrations with DAgger rounds (learning/demonstrations.py): as
# sac_coverage_demo.yaml, and after cloning the actor on the oracle's 400 actions its mean
# action plays the training objects for a few rounds; the oracle labels every state it
# visits (the nearest of the near-best views to the actor's own action, so the labels do
# not average several good views), the labels join the cloned set and the actor is cloned
# again. Same objects, same 5,000 online steps.
base: sac_coverage_demo.yaml
demonstrations:
  dagger_rounds: 4                # 80 learner episodes a round (one per training object)
  dagger_episodes_per_object: 1
  dagger_tolerance: 0.1           # labels among views gaining >= 90 % of the best gain
  dagger_epochs: 10               # cloning epochs on all labels so far after each round
