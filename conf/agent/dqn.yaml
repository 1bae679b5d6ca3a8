# Plain DQN for comparison: no double Q, uniform replay, the rest as ddqn_per.
defaults:
  - ddqn_per
  - _self_
double_dqn: false
prioritized: false
