"""Monte Carlo over flights: the offline chain with the sensor errors drawn per flight.

Each flight is one independent task, flown by
:func:`rollsf_ros.flight.offline.simulate_offline` (every lane the configuration names) and
reduced to a few numbers per lane; the tasks run in this process, on a process pool or on
Dask distributed, and the results depend on none of these, nor on the order flights finish
in. The draws, the metrics and the statistics are defined in docs/results.md.

The modules, one idea each: :mod:`.tasks` (the seed tasks: a flight's seeds, draws and
configuration), :mod:`.metrics` (the figures of one flight, per lane), :mod:`.statistics`
(the statistics over the flights), :mod:`.runners` (:func:`~.runners.run_montecarlo`: the
flights in process, on a pool or on Dask), :mod:`.result` (the finished Monte Carlo, its
JSON and the rows streamed to disk), :mod:`.text` (the summary table) and :mod:`.plots`
(``montecarlo.json`` and the histograms). Each name is imported from the module that
defines it. Nothing here imports rclpy.
"""

from __future__ import annotations

__all__: list[str] = []
