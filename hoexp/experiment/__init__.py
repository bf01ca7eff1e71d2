"""Runs and sessions: the tick driven by a clock, recorded to MCAP, a subject's plan-driven session.

No zenoh, pygame or wall clock here: the station, the console and the CLI hand in the clock,
the platform port, the stick source and live sinks.
"""
