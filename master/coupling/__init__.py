"""The coupling: the one time loop, the algorithms, observers, the recorded history, the
signals exchanged and the simulators (FMUs behind one interface)."""
