"""The population layer: studies of many subjects, their statistics and how they look."""
