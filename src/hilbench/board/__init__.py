"""The ultrasonic board at the far end of a USB serial adapter (`hilbench board`)."""
