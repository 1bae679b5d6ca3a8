# The paper's reward: R = 200 N_roi + 1 N_occ + 100 N_visit (free, collision, step: 0).
terms:
  roi: 200.0
  occupied: 1.0
  visit: 100.0
scale: 1.0
