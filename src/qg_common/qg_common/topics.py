"""Topic names of the graph, in one place (relative names resolve under a node's namespace)."""

ENCODER_TOPIC = '/encoder'
CURRENT_COMMAND_TOPIC = '/current_command'
TRACKING_ERROR_TOPIC = '/tracking_error'
STEP_INJECTION_TOPIC = '/step_injection'
PLANT_DIAGNOSTICS_TOPIC = '/plant/diagnostics'
CLOCK_TOPIC = '/clock'

# The frame every stamped message of one axis names.
AXIS_FRAME_ID = 'x_axis'
