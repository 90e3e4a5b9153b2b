"""The engines of a crossing: the co-simulation of two FMUs, the monolithic reference (the
physics in this process) and the static reference."""
