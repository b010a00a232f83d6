# Particle filter weighted at each particle's exact pose (40 rays against the 1 deg bank),
# with online iSAM2 smoothing. Use:  semtrack replay IN.mcap -o OUT.mcap --config particle
version: 1
tracker:
  method: particle
  smoothing: true
