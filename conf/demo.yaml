# vpp-demo: build a scene, walk the camera once along the walls facing inward, and write a
# PNG of what it has seen (ground truth, found/missed cells, coverage per frame, last depth).
defaults:
  - scene: default
  - sensor: default
  - _self_

seed: 0
device: cpu
steps: 40               # frames along the path
path:
  margin: 0.15          # metres from the walls (plants keep a larger wall margin)
  height: 0.6           # fraction of the world's height
  pitch_deg: 20.0       # positive looks down
observability: true     # also report coverage of observable cells (takes a few seconds)
output: demo.png        # written in the run directory (an absolute path goes there instead)

hydra:
  run:
    dir: outputs/demo/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
