"""The command's process: Ctrl-C and signals, temporary folders, progress, the processes beside it."""
