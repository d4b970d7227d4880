"""MCAP bag writing, reading, recovery, replay and road-test analysis."""
