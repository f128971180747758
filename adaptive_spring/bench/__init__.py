"""MAVLink bridge to the physical stand and a simulated stand (issue 4)."""
