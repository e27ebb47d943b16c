"""Code shared by the three FMUs: variable declarations, the FMI adapter base,
geometry (rotation, thruster configuration) and vessel parameters."""
