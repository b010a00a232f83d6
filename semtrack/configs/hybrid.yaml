# Histogram filter for the global, multi-modal belief (recovers from kidnaps) + particle filter
# for the continuous estimate, re-initialised from the histogram when the two disagree.
version: 1
tracker:
  method: hybrid
