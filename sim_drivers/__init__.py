"""The simulated snap-assembly world, simulated driver back-ends and protocol emulators."""
