# Only fruit counts: 200 per newly found ROI cell.
terms:
  roi: 200.0
scale: 1.0
