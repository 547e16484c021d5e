# Perception: the state of a device display read from one camera image.

std_msgs/Header header      # stamp and frame of the image it was read from
bool valid                  # false when the lamps could not all be found (e.g. occluded)
string message              # why not valid
string[] labels             # the lamps' legend, in DeviceDescription order
bool[] lit                  # per lamp: lit
float64[] brightness        # per lamp: mean brightness of its image region [0..1]
string[] lit_labels         # labels of the lit lamps
