# As sac_coverage_demo.yaml with twice the training parts (48 instead of 24), tried in
# issue 10 for the test parts, where rl is furthest from greedy; not shipped (README: More
# training parts). `viewplan train --config sac_coverage_demo_parts48.yaml --threads 1`.
base: sac_coverage_demo.yaml
parts: {set_seed: 0, train: 48, val: 4}
