encoder: pcn
sizes: cpu
head:
- 256
- 128
in_channels: 4
state_points: 256
phi_encoding: sincos
