"""Generic pieces shared by both FMUs: the Zhai integrator and the FMI interface-table helpers.

Both FMUs ship it, each under its own build's name (``mbej_common_<digest>``, fmu_build),
so two FMUs, or two builds of one, never share or replace each other's copy in one interpreter.
Nothing in here knows about vehicles or joints.
"""
