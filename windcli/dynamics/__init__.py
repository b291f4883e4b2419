"""Time-domain (RMS) simulation of the park carrying out system operator requests: the DFIG and
its controls (``dfig``), the park's DAE and its integration (``simulate``), input files
(``inputs``) and post-processing (``summary``). See docs/dynamics.md."""
