# The reference implementation's camera: 80 x 60 rays whose corner rays are 3 m long and
# whose rays all end on the plane through those corners' endpoints, 1.99 m ahead. Its
# corner rays turn the axis 40 deg sideways and 30 deg up, so they span 80 x 74 deg of the
# image plane (2 atan(tan 30 / cos 40)); with that field of view vpp's pinhole rays end
# where the reference's do. Each frame sees 0.56 of the volume of sensor=default's.
defaults:
  - default
  - _self_
camera:
  v_fov_deg: 74.0      # the reference's corner rays' vertical field of view (the paper: 60)
  range_mode: plane    # rays end on the plane of the corner rays' endpoints (default: sphere)
