"""teleop: MuJoCo scenes of the three papers, scripted experts, devices, the recorder."""
