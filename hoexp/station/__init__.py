"""The real-time station: zenoh transport, the real-time clock, the platform link and process,
the stick, the PFD (pygame) and the loop process that runs one real-time run (``loop``).

Needs the ``station`` extra; importing this package imports none of it.
"""
