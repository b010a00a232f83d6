# Tracking from images through the shipped ray networks (semtrack/models/small.ckpt): their rays
# are noisier than the simulated sensor the default temperatures were fitted on, so the filters
# temper the likelihood more. Fitted on validation walks (eval track --sensor model --seed 6,
# homes 6000-6019, 100 frames; success@1 m histogram 0.85 -> 0.95, particle 0.80 -> 0.95), never
# on the reported seed 5. Use:  semtrack replay walk.mcap -o out.mcap --config images
version: 1
tracker:
  histogram:
    temperature: 0.1
  particle:
    temperature: 0.3
