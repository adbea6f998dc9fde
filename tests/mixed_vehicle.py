"""A mixed, tapered two-ring vehicle for tests: a differential ring of six modules and an
absolute ring of eight, of another radius and ADC (docs/manifest.md "vehicle")."""

MIXED_VEHICLE = """[vehicle]
radius_m = 0.1
length_m = 1.0
adc_bits = 12

[[vehicle.rings]]
name = "fore"
segment_length_m = 0.5
port_separation_rad = 1.0471975511965976
module_angles_rad = [0.5236, 1.5708, 2.618, 3.6652, 4.7124, 5.7596]

[[vehicle.rings]]
name = "aft"
ports = 1
radius_m = 0.06
x_m = -0.3
adc_bits = 17
segment_length_m = 0.5
module_angles_rad = [0.0, 0.7854, 1.5708, 2.3562, 3.1416, 3.927, 4.7124, 5.4978]
"""
