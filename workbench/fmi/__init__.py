"""Running FMUs: archive checks, the ctypes FMI layer, the child process, name maps and the FMU
plant."""
