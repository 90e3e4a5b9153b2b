"""What the user gives: the scenario, its checks, and every input file checked before it is read."""
