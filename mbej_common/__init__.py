"""Generic pieces shared by both FMUs: the Zhai integrator and the FMI interface-table helpers.

The package name is unique to this project, so shipping it inside both FMUs is safe: when both
FMUs run in one interpreter they share one copy of identical code from the same build.
Nothing in here knows about vehicles or joints.
"""
