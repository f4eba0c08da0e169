"""augment: speed change and time-warp, filtering, stereo overlap calibration (`dpl augment`)."""
