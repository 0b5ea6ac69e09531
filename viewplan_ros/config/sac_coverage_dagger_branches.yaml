# As sac_coverage_dagger.yaml, and in every DAgger round each state the learner visits also
# gets 8 cache-labelled branches (another candidate's view taken there: next state, reward and
# end from the cache), as the oracle's states do. Critic serving picks among the actor's
# draws on the learner's own states; without these the critics saw other actions only on
# the oracle's states. Same objects, same 5,000 online steps.
base: sac_coverage_dagger.yaml
demonstrations:
  dagger_counterfactuals: 8       # as counterfactuals: half among the 32 best, half from all
