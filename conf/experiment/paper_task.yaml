# @package _global_
# experiment=paper on the reference's task: its scenes (scene=paper_task: VG07_6 and
# three variants, its placement) and its camera (sensor=paper_task: rays ending on the
# corner rays' plane). Needs VG07_6's files in $VPP_DATA/vg07_6. The scene and sensor
# options also combine with any other experiment, vpp-eval and vpp-demo.
defaults:
  - paper
  - override /scene: paper_task
  - override /sensor: paper_task
  - _self_
