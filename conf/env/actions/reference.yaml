# The reference code's steps: 0.20 m moves, 15 deg turns; pitch kept within +-60 deg.
move_step: 0.2
turn_step_deg: 15.0
pitch_limit_deg: 60.0
roll: false
