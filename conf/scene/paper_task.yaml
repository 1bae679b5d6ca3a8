# The reference implementation's training scenes (zengxyu/vpp-learning), the task the
# paper's figures come from: four plants, one each of VG07_6, a more occluded variant, one
# without fruit and one with a single fruit, made from VG07_6's files (vpp.scene.variants),
# placed by the reference's rule: lower box corners 50 cells apart, boxes may overlap.
# Needs VG07_6.binvox and VG07_6_fruits.binvox in $VPP_DATA/vg07_6 (github.com/zengxyu/vpp-learning, data/).
defaults:
  - default
  - _self_
plants: [VG07_6, VG07_6_more_occ, VG07_6_no_fruits, VG07_6_one_fruit]
plant_draw: cycle      # plant k is plants[k % 4]: one of each, in the reference's order
placement: reference   # min_spacing between the boxes' lower corners, not their edges
plant_data: ${oc.env:VPP_DATA,null}  # the folder holding vg07_6/ (or VG07_6's files)
