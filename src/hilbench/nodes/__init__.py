"""The bench's nodes: each plays one part of the world around the DUT on the run's bus."""
