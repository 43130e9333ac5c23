"""The world around the chair: obstacles, the chair's outline, the sensor ring."""
