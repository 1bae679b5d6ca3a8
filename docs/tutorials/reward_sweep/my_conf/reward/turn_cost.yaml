# The paper's reward plus a cost per turn step (15 degrees) turned (my_rewards.turning).
terms:
  roi: 200.0
  occupied: 1.0
  visit: 100.0
  turning:
    weight: -100.0
    fn: my_rewards:turning
scale: 0.001
