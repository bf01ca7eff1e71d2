"""The simulated world, one tick at a time: pure, steppable, no I/O and no wall clock.

``tick`` is the 100 Hz unit (controlled element Kc/s², washout, display values, platform
state in and setpoint out) with a leading batch axis; ``clock`` drives it for a run under the
fast clock and defines the ports that meet it (stick sources, platforms). ``lti``, ``vehicle``,
``forcing``, ``pilot`` (the McRuer-type simulated pilot with remnant), ``platform`` (the
platform model), ``sources`` (who acts: the simulated pilot), ``signals`` (the tick's signals
with units and labels) and ``closed_loop`` (crossover, phase margin, remnant gain K_n) are the
parts. The real-time clock, zenoh and pygame sit above, in :mod:`hoexp.station`.
"""
