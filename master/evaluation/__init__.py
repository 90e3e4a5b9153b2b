"""What a crossing is worth: impact factors (mu, IM), beam amplification, weld fatigue, the
summary, the reports and the output files."""
