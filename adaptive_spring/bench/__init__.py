"""MAVLink bridge to the physical stand, and a simulated stand (see docs/bench-protocol.md)."""
