# What a robot knows of a device before using it: its controls and its display legend
# (printed on the panel). Not its behaviour. Published latched by the simulated robot.

std_msgs/Header header
string device               # device name
string[] buttons            # button names
string[] actions            # actions the ExecuteActions server runs for this device
string[] indicator_labels   # display lamps' legend, row by row, left to right
uint32[] indicator_rows     # lamps per display row, top to bottom (sum = len(indicator_labels))
