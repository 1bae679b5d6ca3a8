# The ten actions plus roll left / right (ids 10 and 11).
defaults:
  - reference
  - _self_
roll: true
