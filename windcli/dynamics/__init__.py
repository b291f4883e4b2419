"""Time-domain (RMS) simulation of the park carrying out system operator requests: the run
(``simulate``, an orchestrator; ``run.simulate_park`` from the inputs as a user gives them), its
events and schedule of dispatches (``events``, ``schedule``), the park controller
(``controller``, with the ramps of ``supervisor``), the park's DAE and its integration (``dae``,
``integrator``), the DFIG models chosen from one table (``machines.registry``), input files
(``inputs``), the result and its post-processing (``result``, ``summary``, ``figures``). See
docs/dynamics.md."""
