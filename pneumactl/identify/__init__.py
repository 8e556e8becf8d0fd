"""A model of the user's own rig from its logs: `replay` (the model against a run, channel by
channel) and `identify` (grey-box plant values with confidence intervals, written as a recipe
overlay). Both drive the rig's own plant code with the commands a log recorded."""
