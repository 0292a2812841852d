"""The dimensions the generated collision geometry is built from [m] (light: a task
file's defaults are read here without loading the mesh code)."""

#: Dynamixel XM430-W350 body: width, height, depth (along the horn axis) [m].
XM430 = (0.0285, 0.0465, 0.034)
#: Distance from the horn axis to the near end of the body along its height [m].
XM430_AXIS_FROM_END = 0.012
PLATE = 0.004  # bracket plate thickness [m]
FINGER = (0.060, 0.005, 0.020)  # finger length (along the tool), thickness, height [m]
FINGER_OVERHANG = 0.012  # fingers reach this far past the tool tip [m]
PEN_RADIUS = 0.006
PEN_LENGTH = 0.120
PEN_PLAY = 0.0005  # gap between the held pen and each jaw [m]
LOOP_RADIUS = 0.015  # buzzer loop: ring radius and wire radius [m]
LOOP_WIRE = 0.002
CYLINDER_SECTIONS = 24
