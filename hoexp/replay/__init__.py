"""Replay in the Rerun viewer (extra ``replay``): runs as rerun recordings (``log``), the
blueprint (``blueprint``), analysis charts (``analysis``), the viewer and ``.rrd`` files
(``viewer``) and the live sink of a running loop (``live``)."""
