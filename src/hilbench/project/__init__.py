"""A user's own project of scenarios and campaigns (`hilbench init`)."""
