"""Foundation: errors, defaults, threads, interrupts, JSON, files, units, clocks and the plant
protocols.

The lowest layer: it imports nothing else of the workbench."""
