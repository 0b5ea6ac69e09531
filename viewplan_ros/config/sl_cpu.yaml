# SL pose regression, CPU defaults (SPEC §6: Huber, Adam 1e-3 -> 0 linear, batch 32).
# viewplan train-sl --encoder pcn --data datasets/sl_train
points: 256          # train on a random 256 of the 512 stored points (2x faster)
bf16: true
epochs: 16
phi_encoding: sincos   # (cos φ, sin φ) instead of the paper's linear φ, which wraps at 0 = 2π
batch_size: 32
learning_rate: 1.0e-3
val_fraction: 0.1
patience: 0          # early stopping after this many epochs without a better val loss (0: off)
seed: 0
sizes: cpu           # or "paper" (GPU), or explicit encoder kwargs
head: [256, 128]
huber_delta: 1.0
torch_threads: 1
