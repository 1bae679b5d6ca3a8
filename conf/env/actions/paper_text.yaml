# The step sizes the paper's text gives: 2 cm moves, 20 deg turns.
defaults:
  - reference
  - _self_
move_step: 0.02
turn_step_deg: 20.0
